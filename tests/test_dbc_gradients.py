"""Gradient routing of DBCSAC: which loss trains which network, targets, train/eval modes, update orders."""

import pytest
import torch as th
from dbc_fakes import TinyImageEnv, single_thread, tiny_dbc_kwargs  # noqa: F401  (single_thread is a fixture)
from torch import nn

from sb3_dbc import DBCSAC
from sb3_dbc.losses import bisimulation_loss

pytestmark = pytest.mark.usefixtures("single_thread")


def snapshot(module: nn.Module) -> dict[str, th.Tensor]:
    return {name: p.detach().clone() for name, p in module.named_parameters()}


def changed(before: dict[str, th.Tensor], module: nn.Module) -> set[str]:
    return {name for name, p in module.named_parameters() if not th.equal(before[name], p.detach())}


@pytest.fixture
def model() -> DBCSAC:
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs())
    model.learn(32)  # fills the buffer with random steps, no update yet (learning_starts=32)
    assert model._n_updates == 0
    return model


def encode(model: DBCSAC):
    data = model.replay_buffer.sample(16)
    obs = model.policy.preprocess(data.observations)
    h = model.policy.encoder.trunk(obs)
    return data, obs, h


def test_parts_are_wired_as_in_dbc(model):
    policy = model.policy
    # One conv trunk, shared by the critic's encoder and the actor; separate heads; the target has its own copy.
    assert model.actor.features_extractor.trunk is policy.encoder.trunk
    assert model.actor.features_extractor.head is not policy.encoder.head
    assert policy.target_encoder is not policy.encoder
    actor_param_ids = {id(p) for p in policy.actor_parameters()}
    assert not actor_param_ids & {id(p) for p in policy.encoder.parameters()}
    assert {id(p) for p in policy.encoder.parameters()} <= {
        id(p) for g in model.critic.optimizer.param_groups for p in g["params"]
    }
    # The target critic starts equal to the critic, encoder included.
    for p, p_target in zip(model.critic.parameters(), model.critic_target.parameters(), strict=True):
        assert th.equal(p, p_target)


def test_actor_step_leaves_the_encoder_unchanged(model):
    _, _, h = encode(model)
    encoder, critic, actor = snapshot(model.policy.encoder), snapshot(model.critic), snapshot(model.actor)
    model._update_actor_and_alpha(h.detach())
    assert not changed(encoder, model.policy.encoder)
    assert not changed(critic, model.critic)
    actor_changed = changed(actor, model.actor)
    assert any(name.startswith("features_extractor.head.") for name in actor_changed)  # the actor's own head learns
    assert not any(name.startswith("features_extractor.trunk.") for name in actor_changed)
    assert any(name.startswith("latent_pi.") for name in actor_changed)


def test_critic_step_trains_the_encoder_not_the_actor(model):
    data, _, h = encode(model)
    with th.no_grad():
        target_next_z = model.policy.target_encoder(model.policy.preprocess(data.next_observations))
        next_h = model.policy.encoder.trunk(model.policy.preprocess(data.next_observations))
        target_q = model.policy.soft_td_target(data.rewards, data.dones, next_h, target_next_z, th.tensor(0.1), model.gamma)
    encoder, actor_head = snapshot(model.policy.encoder), snapshot(model.actor.features_extractor.head)
    model._step(model.policy.critic_loss(model.policy.encoder.head(h), data.actions, target_q), [model.critic.optimizer])
    assert {n for n in changed(encoder, model.policy.encoder) if n.startswith("trunk.")}
    assert {n for n in changed(encoder, model.policy.encoder) if n.startswith("head.")}
    assert not changed(actor_head, model.actor.features_extractor.head)


def test_bisimulation_loss_trains_the_encoder_through_z_only(model):
    data, obs, h = encode(model)
    z = model.policy.encoder.head(h)
    objective = model.policy.aux_objective
    mu, sigma = objective.transition_model(z, data.actions)
    perm = th.randperm(z.shape[0])
    mu, sigma = mu.detach(), sigma.detach()  # zbar: what the objective feeds the bisimulation target
    bisim = bisimulation_loss(z, z[perm], data.rewards, data.rewards[perm], mu, sigma, mu[perm], sigma[perm], 0.99)
    encoder_params = list(model.policy.encoder.parameters())
    grads = th.autograd.grad(bisim, encoder_params + list(objective.parameters()), allow_unused=True, retain_graph=True)
    encoder_grads, objective_grads = grads[: len(encoder_params)], grads[len(encoder_params) :]
    assert all(g is not None and g.abs().sum() > 0 for g in encoder_grads)
    assert all(g is None for g in objective_grads)  # the dynamics prediction in the target carries no gradient

    # One encoder + dynamics step on the full auxiliary objective changes the encoder and the dynamics head.
    before_encoder, before_objective = snapshot(model.policy.encoder), snapshot(objective)
    with th.no_grad():
        next_z = model.policy.encoder(model.policy.preprocess(data.next_observations))
    aux = objective(model._latent_batch(data, obs, z, next_z, next_z, model.gamma))
    model._step(aux["loss"], [model.policy.encoder_optimizer, model.policy.aux_optimizer])
    assert changed(before_encoder, model.policy.encoder) == set(before_encoder)
    assert changed(before_objective, objective)


def test_bisim_coef_scales_only_the_encoder_gradient(model):
    """With the same random draws, bisim_coef changes the latent's gradient but not the dynamics head's."""
    data, obs, h = encode(model)
    objective = model.policy.aux_objective
    results = []
    for coef in (0.0, 0.5):
        objective.bisim_coef = coef
        z = model.policy.encoder.head(h.detach()).detach().requires_grad_(True)
        th.manual_seed(3)
        loss = objective(model._latent_batch(data, obs, z, z.detach(), z.detach(), model.gamma))["loss"]
        results.append(th.autograd.grad(loss, [z, *objective.parameters()]))
    (z_grad_0, *dyn_0), (z_grad_1, *dyn_1) = results
    assert not th.allclose(z_grad_0, z_grad_1)
    for g0, g1 in zip(dyn_0, dyn_1, strict=True):
        assert th.allclose(g0, g1)


def test_target_networks_move_only_by_polyak_averaging():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(target_update_interval=3))
    model.learn(32)
    target = snapshot(model.critic_target)
    model._n_updates = 1  # steps 1 and 2 are not target-update steps (global counter % 3 != 0)
    model.train(gradient_steps=2, batch_size=16)
    assert not changed(target, model.critic_target)
    assert changed(snapshot(model.critic), model.critic_target)  # the critic did move away from the target
    model.train(gradient_steps=1, batch_size=16)  # step 3: Polyak update
    assert changed(target, model.critic_target)
    # tau = 1 copies: the whole target (Q heads with tau, encoder with encoder_tau) equals the critic afterwards.
    model.tau, model.encoder_tau = 1.0, 1.0
    model._update_targets()
    for p, p_target in zip(model.critic.parameters(), model.critic_target.parameters(), strict=True):
        assert th.equal(p, p_target)


def test_encoder_tau_and_tau_are_separate():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(tau=1.0, encoder_tau=0.0, target_update_interval=1))
    model.learn(32)
    target_encoder = snapshot(model.policy.target_encoder)
    model.train(gradient_steps=1, batch_size=16)
    assert not changed(target_encoder, model.policy.target_encoder)  # encoder_tau = 0: frozen
    for name, p in model.critic.named_parameters():
        if not name.startswith("features_extractor."):
            assert th.equal(p, dict(model.critic_target.named_parameters())[name])  # tau = 1: Q heads copied


def test_actor_update_frequency_follows_the_global_counter():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(actor_update_freq=2))
    model.learn(32)
    actor = snapshot(model.actor.latent_pi)
    model._n_updates = 1  # odd: no actor update in this train() call of one step...
    model.train(gradient_steps=1, batch_size=16)
    assert not changed(actor, model.actor.latent_pi)
    model.train(gradient_steps=1, batch_size=16)  # ...counter 2: actor update, though it is a new train() call
    assert changed(actor, model.actor.latent_pi)
    assert model._n_updates == 3


def test_fused_order_matches_sequential_when_the_critic_step_is_negligible():
    """Fused takes the auxiliary gradient before the critic step; with a vanishing critic step the two orders must
    agree on the encoder and dynamics (this fails if the critic gradient leaks into the encoder optimizer)."""
    results = {}
    # SGD: an update proportional to the gradient (Adam's first step is sign(gradient) * lr, noisy near 0).
    policy_kwargs = dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8), optimizer_class=th.optim.SGD)
    for order in ("fused", "sequential"):
        kwargs = tiny_dbc_kwargs(update_order=order, critic_lr=1e-12, encoder_lr=0.1, policy_kwargs=policy_kwargs)
        model = DBCSAC("CnnPolicy", TinyImageEnv(), **kwargs)
        model.learn(32)
        model.train(gradient_steps=1, batch_size=16)
        results[order] = model
    fused, sequential = results["fused"], results["sequential"]
    for module in ("encoder", "aux_objective"):
        params_f = dict(getattr(fused.policy, module).named_parameters())
        for name, p in getattr(sequential.policy, module).named_parameters():
            assert th.allclose(p, params_f[name], atol=1e-6), f"{module}.{name}"
    # Same critic step in both orders (the TD loss is evaluated at the same parameters).
    q_f = {n: p for n, p in fused.critic.named_parameters() if not n.startswith("features_extractor.")}
    for name, p in sequential.critic.named_parameters():
        if name in q_f:
            assert th.allclose(p, q_f[name], atol=1e-9)


def test_training_and_evaluation_modes(model):
    policy = model.policy
    policy.predict(TinyImageEnv().observation_space.sample())
    assert not policy.training and not policy.aux_objective.training and not model.actor.training
    model.train(gradient_steps=1, batch_size=16)
    assert policy.training and policy.aux_objective.training and model.critic.training and model.actor.training
    assert not model.critic_target.training  # target networks always stay in eval mode
