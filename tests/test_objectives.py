"""The objectives of sb3_dbc.objectives (their losses against hand-computed values, gradients and errors);
the bisimulation distances are in test_distances.py, the networks in test_networks.py."""

import math

import numpy as np
import pytest
import torch as th
from dbc_fakes import latent_batch
from gymnasium import spaces
from torch import nn

from sb3_dbc.losses import transition_loss
from sb3_dbc.objectives import (
    BisimulationObjective,
    CastroBisimObjective,
    ContrastiveObjective,
    DeepMDPObjective,
    NoAuxiliaryObjective,
    ReconstructionObjective,
)
from sb3_dbc.objectives.castro import castro_bisim_target
from sb3_dbc.objectives.contrastive import info_nce_loss

ACTIONS = spaces.Box(-1.0, 1.0, (2,), np.float32)


def t(values) -> th.Tensor:
    return th.tensor(values, dtype=th.float32)


def image_space(channels: int, size: int) -> spaces.Box:
    return spaces.Box(0, 255, (channels, size, size), np.uint8)


def zero_parameters(module: nn.Module) -> None:
    with th.no_grad():
        for p in module.parameters():
            p.zero_()


# ----------------------------------------------------------------------------------------------------------------
# No objective
# ----------------------------------------------------------------------------------------------------------------


def test_no_objective_is_a_constant_without_parameters():
    objective = NoAuxiliaryObjective(3, ACTIONS)
    out = objective(latent_batch())
    assert set(out) == {"loss"} and out["loss"].item() == 0.0
    assert not out["loss"].requires_grad  # DBCSAC skips the auxiliary backward and steps on this
    assert not list(objective.parameters())


# ----------------------------------------------------------------------------------------------------------------
# Reconstruction
# ----------------------------------------------------------------------------------------------------------------


def test_reconstruction_loss_hand_value_and_gradients():
    objective = ReconstructionObjective(
        2, ACTIONS, image_space(3, 16), reconstruction_coef=2.0, latent_l2_coef=0.1, num_layers=2
    )
    zero_parameters(objective)  # the decoder outputs 0 everywhere, whatever z
    z = t([[3.0, 4.0], [0.0, 0.0]]).requires_grad_(True)
    images = th.full((2, 3, 16, 16), 0.75)
    out = objective(latent_batch(2, 2, z=z, observations=images))
    # target = image - 0.5 = 0.25 -> MSE 0.0625; latent term mean(0.5 * [25, 0]) = 6.25; 2 * 0.0625 + 0.1 * 6.25 = 0.75
    assert out["reconstruction_loss"].item() == pytest.approx(0.0625)
    assert out["latent_l2"].item() == pytest.approx(6.25)
    assert out["loss"].item() == pytest.approx(0.75)
    out["loss"].backward()
    # Zero decoder weights pass no gradient to z: only the latent penalty does, 0.1 * z / B.
    assert th.allclose(z.grad, 0.1 * z.detach() / 2)
    # The decoder learns: its last layer's bias gets the MSE gradient 2 * mean(0 - 0.25) * coef per channel.
    assert objective.decoder.deconvs[-1].bias.grad.abs().sum() > 0


def test_reconstruction_loss_is_in_the_decoders_float_type():
    objective = ReconstructionObjective(2, ACTIONS, spaces.Box(-1, 1, (3,), np.float32), latent_l2_coef=0.0).double()
    z = th.ones(2, 2, dtype=th.float64, requires_grad=True)
    out = objective(latent_batch(2, 2, z=z, observations=th.ones(2, 3, dtype=th.float64) / 3))
    assert out["loss"].dtype == th.float64  # not rounded to float32 on the way (a model converted with .double())
    out["loss"].backward()
    assert z.grad.dtype == th.float64
    single = ReconstructionObjective(2, ACTIONS, spaces.Box(-1, 1, (3,), np.float32), latent_l2_coef=0.0)
    for states in ((th.ones(2, 3) / 3).to(th.bfloat16), th.ones(2, 3, dtype=th.float64)):  # bf16 autocast, dm-control
        assert single(latent_batch(2, 2, observations=states))["loss"].dtype == th.float32


def test_reconstruction_of_state_vectors_and_centering_only_for_images():
    objective = ReconstructionObjective(2, ACTIONS, spaces.Box(-1, 1, (3,), np.float32), latent_l2_coef=0.0)
    zero_parameters(objective)
    with th.no_grad():
        objective.decoder[-1].bias.copy_(t([1.0, 0.0, 0.0]))
    states = t([[1.0, 2.0, 0.0], [1.0, 0.0, 2.0]])
    out = objective(latent_batch(2, 2, observations=states))
    assert out["reconstruction_loss"].item() == pytest.approx((4 + 4) / 6)  # no 0.5 offset for state vectors
    with pytest.raises(ValueError, match="needs the observations in the LatentBatch"):
        objective(latent_batch(2, 2))
    with pytest.raises(ValueError, match="do not match the decoder's output"):
        ReconstructionObjective(2, ACTIONS, image_space(3, 16), num_layers=2)(
            latent_batch(2, 2, observations=th.rand(2, 3, 17, 17))
        )
    with pytest.raises(ValueError, match="latent_l2_coef must be a number >= 0, got -1.0"):
        ReconstructionObjective(2, ACTIONS, spaces.Box(-1, 1, (3,), np.float32), latent_l2_coef=-1.0)


# ----------------------------------------------------------------------------------------------------------------
# Contrastive
# ----------------------------------------------------------------------------------------------------------------


def test_info_nce_hand_values():
    eye = th.eye(2)
    loss, accuracy = info_nce_loss(eye, eye)  # scores = I: each row -1 + log(e + 1)
    assert loss.item() == pytest.approx(math.log(1 + math.e) - 1) and accuracy.item() == 1.0
    loss, accuracy = info_nce_loss(eye, eye.flip(0))  # every positive scores 0, every negative 1
    assert loss.item() == pytest.approx(math.log(1 + math.e)) and accuracy.item() == 0.0
    loss, _ = info_nce_loss(eye, eye, temperature=0.5)  # scores = 2I
    assert loss.item() == pytest.approx(math.log(1 + math.e**2) - 2)
    with pytest.raises(ValueError, match="must both have shape"):
        info_nce_loss(th.ones(2, 3), th.ones(3, 3))
    with pytest.raises(ValueError, match="temperature must be > 0"):
        info_nce_loss(eye, eye, temperature=0.0)


def test_contrastive_objective_keys_and_gradient_routing():
    data = latent_batch(6, 3)
    for keys, key_tensor in (("target", data.target_next_z), ("online", data.next_z)):
        objective = ContrastiveObjective(3, ACTIONS, contrastive_coef=2.0, temperature=0.5, contrastive_keys=keys)
        out = objective(data)
        predictions = objective.predictor(th.cat([data.z, data.actions], dim=1))
        expected, accuracy = info_nce_loss(predictions, key_tensor, 0.5)
        assert out["contrastive_loss"].item() == pytest.approx(expected.item())
        assert out["loss"].item() == pytest.approx(2.0 * expected.item())
        assert out["contrastive_accuracy"].item() == accuracy.item()
    z_grad = th.autograd.grad(out["loss"], data.z)[0]
    assert z_grad.abs().sum() > 0
    with pytest.raises(ValueError, match="Unknown contrastive_keys 'next'; accepted: target, online"):
        ContrastiveObjective(3, ACTIONS, contrastive_keys="next")


# ----------------------------------------------------------------------------------------------------------------
# DeepMDP
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("reward_input", ["latent_action", "next_latent"])
def test_deepmdp_hand_value(reward_input):
    objective = DeepMDPObjective(2, ACTIONS, transition_model="deterministic", reward_input=reward_input)
    zero_parameters(objective)  # predicted next latent 0, predicted reward 0
    data = latent_batch(2, 2, next_z=t([[1.0, 2.0], [3.0, 0.0]]), rewards=t([[1.0], [3.0]]))
    out = objective(data)
    # transition: mean(0.5 * [1, 4, 9, 0]) = 1.75 (unit sigma); reward: mean([1, 9]) = 5
    assert out["transition_loss"].item() == pytest.approx(1.75)
    assert out["reward_loss"].item() == pytest.approx(5.0)
    assert out["loss"].item() == pytest.approx(6.75)
    assert set(out) == {"loss", "transition_loss", "reward_loss"}  # no bisimulation term
    assert objective.reward_decoder[0].in_features == (4 if reward_input == "latent_action" else 2)


def test_deepmdp_uses_dbcs_dynamics_head():
    objective = DeepMDPObjective(3, ACTIONS, transition_model="ensemble", ensemble_size=2)
    data = latent_batch()
    out = objective(data)
    mu, sigma = objective.transition_model(data.z, data.actions)
    assert mu.shape == (2, 4, 3)
    assert out["transition_loss"].item() == pytest.approx(transition_loss(mu, sigma, data.next_z).item())
    # With DBC's reward decoder input, the state dict is BisimulationObjective's.
    dbc_like = DeepMDPObjective(3, ACTIONS, reward_input="next_latent")
    BisimulationObjective(3, ACTIONS).load_state_dict(dbc_like.state_dict())
    with pytest.raises(ValueError, match="Unknown reward_input 'reward'; accepted: latent_action, next_latent"):
        DeepMDPObjective(3, ACTIONS, reward_input="reward")
    with pytest.raises(ValueError, match="Unknown transition_model 'linear'"):
        DeepMDPObjective(3, ACTIONS, transition_model="linear")


# ----------------------------------------------------------------------------------------------------------------
# Castro et al. 2020
# ----------------------------------------------------------------------------------------------------------------


def test_castro_target_hand_value():
    target = castro_bisim_target(t([1.0, 0.0]), t([0.0, 0.0]), t([2.0, 3.0]), 0.5, same_state=th.tensor([False, True]))
    assert th.allclose(target, t([2.0, 0.0]))  # |1 - 0| + 0.5 * 2, and a state with itself: 0


def constant_psi(objective: CastroBisimObjective, online: float, target: float) -> None:
    zero_parameters(objective)
    with th.no_grad():
        objective.psi.out.bias.fill_(online)
        objective.psi_target.out.bias.fill_(target)


def test_castro_objective_all_pairs_hand_value():
    objective = CastroBisimObjective(2, ACTIONS, discount=0.5)
    constant_psi(objective, online=1.0, target=2.0)
    out = objective(latent_batch(2, 2, rewards=t([[1.0], [3.0]])))
    # Pairs (0,0), (0,1), (1,0), (1,1): targets 0, |1-3| + 0.5 * 2 = 3, 3, 0; estimates 1 -> (1 + 4 + 4 + 1) / 4
    assert out["psi_loss"].item() == pytest.approx(2.5)
    assert out["psi_target"].item() == pytest.approx(1.5)
    assert out["psi_distance"].item() == pytest.approx(1.0)


def test_castro_objective_permutation_pairs_and_encoder_gradient():
    objective = CastroBisimObjective(3, ACTIONS, discount=0.9, psi_pairs="permutation", psi_coef=0.5)
    data = latent_batch(6, 3)
    th.manual_seed(7)
    out = objective(data)
    th.manual_seed(7)
    perm = th.randperm(6)
    r = data.rewards.reshape(-1)
    with th.no_grad():
        expected_target = castro_bisim_target(
            r, r[perm], objective.psi_target(data.target_next_z, data.target_next_z[perm]), 0.9, th.arange(6) == perm
        )
        expected = (objective.psi(data.z, data.z[perm]) - expected_target).pow(2).mean()
    assert out["psi_loss"].item() == pytest.approx(expected.item())
    assert out["loss"].item() == pytest.approx(0.5 * expected.item())
    # J(phi, psi): the loss trains psi and reaches the encoder through z; the target network gets nothing.
    out["loss"].backward()
    assert data.z.grad.abs().sum() > 0 and objective.psi.hidden.weight.grad.abs().sum() > 0
    assert all(p.grad is None and not p.requires_grad for p in objective.psi_target.parameters())


def test_castro_target_network_polyak():
    objective = CastroBisimObjective(2, ACTIONS, psi_tau=0.25)
    assert all(th.equal(p, q) for p, q in zip(objective.psi.parameters(), objective.psi_target.parameters(), strict=True))
    constant_psi(objective, online=4.0, target=0.0)
    objective.update_targets()
    assert objective.psi_target.out.bias.item() == pytest.approx(1.0)  # 0.75 * 0 + 0.25 * 4
    with pytest.raises(ValueError, match=r"psi_tau must be a number in \[0, 1\], got 2.0"):
        CastroBisimObjective(2, ACTIONS, psi_tau=2.0)
    with pytest.raises(ValueError, match="Unknown psi_pairs 'some'; accepted: all, permutation"):
        CastroBisimObjective(2, ACTIONS, psi_pairs="some")
