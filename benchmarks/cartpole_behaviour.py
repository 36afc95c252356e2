"""What a cartpole-swingup policy does, from the physics rather than the return: how much of each episode the pole
is upright, how fast it turns, where the cart is.

A return of about 200-270 on cartpole-swingup can come from a pole swung round and round (dm-control's reward
multiplies uprightness, centring, small control and small angular velocity), or from a pole balanced part of the
time. This script runs a saved model of ``benchmarks/planet100k.py`` (its run folder's ``model.zip``) for a few
deterministic episodes on fresh seeds and prints, per episode: the return, the share of agent steps with the pole
upright (cos(angle) > 0.9) and below horizontal (cos(angle) < 0), the median angular speed, the median distance of
the cart from the centre, the net number of full turns, and cos(angle) every 10th agent step.

With ``--actor`` it also samples the actor's squashed Gaussian at the episode's states and prints what the tanh
log-determinant does there: the share of samples ``u`` with ``|u| > 5``, where SB3's ``log(1 - a^2 + 1e-6)`` and the
exact ``log(1 - tanh(u)^2)`` (DrQ's) differ by more than 2.5% of ``1 - a^2``, and the entropy estimate ``-log pi``
with each, against the model's target entropy and temperature. If the two estimates agree at the states the policy
visits, the choice of log-determinant cannot steer its temperature there. It also prints how far the critic's Q
values spread over the actions at those states: a critic that hardly tells actions apart gives the actor nothing to
commit to. For a DBCSAC model it sets the latent's gap per coordinate over random pairs of those states beside the
gap its bisimulation loss asks for at its fixed point on the episode's rewards (``benchmarks/bisim_scale.py``).

The episodes run on the benchmark's env at the model's own image size and frame stack (84 or 64 px), in the scene of
one of ``planet100k.py``'s settings (``--setting video``: the natural video a ``video`` run trained with).

Run: ``python benchmarks/cartpole_behaviour.py RUN_FOLDER/model.zip [--episodes 2] [--actor] [--setting video]``
(about 30 s per episode).
"""

from __future__ import annotations

import argparse
import importlib

import numpy as np
import torch as th

from sb3_dbc import make_dmc_env
from sb3_dbc.analysis.metric_scale import latent_scale, pair_permutation
from sb3_dbc.common.distributions import tanh_log_abs_det
from sb3_dbc.envs import distractors
from sb3_dbc.losses import DBC_LOSS_FORMS
from sb3_dbc.objective_sac.saving import SAVED_CLASS_KEY, read_saved_data

#: The PlaNet benchmark's cartpole-swingup env (benchmarks/planet100k.py).
ENV_KWARGS = {"image_size": 84, "action_repeat": 8, "frame_stack": 3}
#: The scenes of benchmarks/planet100k.py's settings: "video" is its natural video, the training half of the photos.
SETTINGS = {
    "none": {"distractor": "none"},
    "video": {"distractor": "video", "distractor_kwargs": {"photos": list(distractors.TRAIN_PHOTOS)}},
}


def env_kwargs_for(model, setting: str = "none") -> dict:
    """The benchmark's env at the model's own image size and frame stack (84 or 64 px runs), in one of its settings."""
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {sorted(SETTINGS)}, got {setting!r}")
    shape = model.observation_space.shape
    if shape is None or len(shape) != 3 or shape[0] % 3 or shape[1] != shape[2]:
        raise ValueError(f"expected a model of square stacked RGB frames (3 * frames, H, H), got observations {shape}")
    return {**ENV_KWARGS, "image_size": int(shape[1]), "frame_stack": shape[0] // 3, **SETTINGS[setting]}


def load_model(path: str):
    """The model of a zip saved by any sb3-dbc method (the class it names as its saver)."""
    data, _ = read_saved_data(path)
    module, _, name = str(data.get(SAVED_CLASS_KEY, "")).rpartition(".")
    if not module:
        raise SystemExit(f"{path}: not a model zip saved by an sb3-dbc method")
    return getattr(importlib.import_module(module), name).load(path, buffer_size=1, device="cpu")


def episode_behaviour(model, seed: int, env_kwargs: dict | None = None) -> dict[str, float | list[float]]:
    """One deterministic episode of ``model`` on cartpole-swingup (``env_kwargs``: the benchmark's by default)."""
    env_kwargs = ENV_KWARGS if env_kwargs is None else env_kwargs
    env = make_dmc_env("cartpole", "swingup", seed=seed, **env_kwargs)
    observation, _ = env.reset(seed=seed)
    physics = env.unwrapped.physics
    cosines, velocities, carts, rewards, observations, done = [], [], [], [], [], False
    while not done:
        observations.append(observation)
        action, _ = model.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        cosines.append(float(np.ravel(physics.pole_angle_cosine())[0]))
        velocities.append(float(np.ravel(physics.angular_vel())[0]))
        carts.append(float(np.ravel(physics.cart_position())[0]))
        rewards.append(float(reward))
    cos, vel = np.array(cosines), np.array(velocities)
    seconds_per_agent_step = env_kwargs["action_repeat"] * physics.timestep()
    return {
        "return": sum(rewards),
        "agent_steps": len(cos),
        "upright": float(np.mean(cos > 0.9)),
        "below_horizontal": float(np.mean(cos < 0)),
        "angular_speed": float(np.median(np.abs(vel))),
        "cart_distance": float(np.median(np.abs(carts))),
        # The angle the velocities integrate to over the episode (the last velocity of each agent step, so rough).
        "net_turns": float(abs(np.sum(vel)) * seconds_per_agent_step / (2 * np.pi)),
        "cosines": cosines[::10],
        "observations": np.stack(observations),
        "rewards": np.array(rewards),
    }


#: Where SB3's epsilon log-determinant departs from the exact one by more than 2.5% of 1 - a^2 (4 exp(-10) = 1.8e-4).
SATURATED_U = 5.0


def actor_saturation(model, observations: np.ndarray, samples: int = 64, seed: int = 0) -> dict[str, float]:
    """The actor's squashed Gaussian at ``observations``: ``samples`` draws of ``u`` per state (a seeded generator),
    the share with ``|u| > 5``, and the entropy estimate ``-log pi(a)`` averaged over states and draws with SB3's
    log-determinant ``log(1 - tanh(u)^2 + 1e-6)`` (computed on the float32 action, as SB3 does) and with the exact one.

    :param model: a SAC-family model whose actor has ``get_action_dist_params``
    :param observations: a batch of the env's observations
    :param samples: draws per state
    :param seed: seed of the draws
    :return: ``saturated`` (share), ``entropy_epsilon``, ``entropy_exact``, ``median_std``, ``mean_saturated``
        (share of states whose mean action ``|tanh(mean)|`` exceeds 0.99)
    """
    actor = model.policy.actor
    with th.no_grad():
        obs, _ = model.policy.obs_to_tensor(observations)
        mean, log_std, _ = actor.get_action_dist_params(obs)
        mean, log_std = mean.float(), log_std.float()
        generator = th.Generator(device=mean.device).manual_seed(seed)
        noise = th.randn((samples, *mean.shape), generator=generator, device=mean.device)
        u = mean + log_std.exp() * noise  # (samples, states, action_dim)
        gaussian = th.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(-1)
        epsilon_det = th.log(1 - th.tanh(u) ** 2 + 1e-6).sum(-1)
        exact_det = tanh_log_abs_det(u).sum(-1)
    return {
        "saturated": float((u.abs() > SATURATED_U).float().mean()),
        "entropy_epsilon": float(-(gaussian - epsilon_det).mean()),
        "entropy_exact": float(-(gaussian - exact_det).mean()),
        "median_std": float(log_std.exp().median()),
        "mean_saturated": float((th.tanh(mean).abs() > 0.99).float().mean()),
    }


def critic_readout(model, observations: np.ndarray, n_actions: int = 21) -> dict[str, float]:
    """What the critic reads and how much it tells actions apart, from one encoder pass over ``observations``.

    - ``spread`` and ``q``: at each state, the smaller of the twin Q values for ``n_actions`` actions evenly spaced
      over [-1, 1] (every dimension alike); the median over states of their spread (max - min) and of their
      maximum (the scale to read the spread against);
    - ``l1``, ``dim_std``, ``max_abs``: the scale of the latent the critic reads beside the action: the median over
      states of its L1 norm, the mean over its dimensions of the spread (std) across states, and its largest
      magnitude. A tanh latent stays in [-1, 1] per dimension; an unbounded one can grow until the one action
      input is a small part of what the critic sees;
    - ``action_share``: that part, measured where the critic first combines the two: of the variance of the first
      Linear layer's pre-activations (summed over its units, averaged over the Q heads) over these states and
      actions drawn uniformly from [-1, 1], the share that comes from the action, ``sum(W_a**2) / 3`` against the
      latent's ``sum(Var_states(W_z z))``. 1: the first layer sees only the action; 0: only the state;
    - ``layer_norm_gain``: where the latent's scale comes from: the mean ``|weight|`` of the LayerNorm in the
      critic's encoder (1 at initialisation; ``nan`` without one);
    - ``pair_gap``: the latent's mean ``|z_ik - z_jk|`` per coordinate over the pairs the bisimulation loss forms (each
      state against a random permutation of the states), to set beside what :func:`bisimulation_scale` asks for.

    :param model: a model of the package's SAC scaffold (its critic's features extractor is the encoder)
    :param observations: a batch of the env's observations
    :param n_actions: actions per state
    :return: ``spread``, ``q``, ``l1``, ``dim_std``, ``max_abs``, ``action_share``, ``layer_norm_gain``, ``pair_gap``
    """
    critic = model.critic
    with th.no_grad():
        obs, _ = model.policy.obs_to_tensor(observations)
        z = critic.extract_features(obs, critic.features_extractor)
        n_states, action_dim = len(observations), model.action_space.shape[0]
        grid = th.linspace(-1.0, 1.0, n_actions, device=z.device, dtype=z.dtype)
        actions = grid.repeat(n_states).unsqueeze(1).expand(-1, action_dim)  # state-major: n_actions per state
        q_heads = model.policy.q_values(critic, z.repeat_interleave(n_actions, dim=0), actions)
        q = q_heads.min(dim=1).values.float().reshape(n_states, n_actions)
        z = z.float()
        shares = []
        for q_net in critic.q_networks:
            first = next(layer for layer in q_net if isinstance(layer, th.nn.Linear))
            weight = first.weight.float()
            latent_variance = (z @ weight[:, : z.shape[1]].T).var(0, unbiased=False).sum()
            action_variance = weight[:, z.shape[1] :].pow(2).sum() / 3  # a uniform on [-1, 1] has variance 1/3
            shares.append(float(action_variance / (action_variance + latent_variance)))
        norms = [layer for layer in critic.features_extractor.modules() if isinstance(layer, th.nn.LayerNorm)]
        gains = [float(layer.weight.abs().mean()) for layer in norms if layer.weight is not None]
    return {
        "spread": float((q.max(1).values - q.min(1).values).median()),
        "q": float(q.max(1).values.median()),
        "l1": float(z.abs().sum(1).median()),
        "dim_std": float(z.std(0).mean()),
        "max_abs": float(z.abs().max()),
        "action_share": float(np.mean(shares)),
        "layer_norm_gain": float(np.mean(gains)) if gains else float("nan"),
        "pair_gap": float((z - z[th.as_tensor(pair_permutation(n_states))]).abs().mean()),
    }


def bisimulation_scale(model, rewards: np.ndarray) -> dict[str, float | str] | None:
    """What ``model``'s bisimulation loss asks of its latent at its fixed point, on these rewards.

    From the mean reward term over a random permutation's pairs (:mod:`sb3_dbc.analysis.metric_scale`), at the model's
    bisimulation discount and in its loss's distance: the mean target distance, the gap per latent coordinate that
    gives it, and the LayerNorm gain at which uncorrelated normalised coordinates lie that far apart.

    :param model: a DBCSAC model (None comes back for a model without a bisimulation loss of the paper's or the
        authors' form: SAC, DrQ, or MICo and SimSR, whose targets differ)
    :param rewards: rewards of agent steps, e.g. an episode's
    :return: ``discount``, ``distance``, ``reward_term``, ``target``, ``gap`` and ``gain``, or None
    """
    distance = getattr(model, "bisim_distance", None)
    if distance not in DBC_LOSS_FORMS:
        return None
    discount = model.gamma if model.bisim_discount is None else model.bisim_discount
    latent_dim = model.critic.features_extractor.features_dim
    scale = latent_scale(np.asarray(rewards), discount, distance=distance, latent_dim=latent_dim)
    return {"discount": discount, "distance": distance, **scale}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a run's model.zip")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=5000, help="the first episode's seed (fresh: not a training one)")
    parser.add_argument(
        "--actor", action="store_true", help="also the actor's saturation and entropy estimates, and the critic's readout"
    )
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="none", help="the scene: planet100k's setting (none)")
    args = parser.parse_args()
    th.set_num_threads(1)
    model = load_model(args.model)
    env_kwargs = env_kwargs_for(model, args.setting)
    print(
        f"{args.model}: {type(model).__name__}, {model.num_timesteps} agent steps; "
        f"{env_kwargs['image_size']} px, setting {args.setting}"
    )
    if args.actor:
        squash = getattr(model.policy, "squash_log_det", "epsilon")
        log_ent_coef = getattr(model, "log_ent_coef", None)  # None: a fixed coefficient
        temperature = float(th.exp(log_ent_coef.detach()) if log_ent_coef is not None else model.ent_coef_tensor)
        print(
            f"  trained with the {squash} log-determinant; temperature {temperature:.4f}, "
            f"target entropy {model.target_entropy}"
        )
    for seed in range(args.seed, args.seed + args.episodes):
        b = episode_behaviour(model, seed, env_kwargs)
        print(
            f"seed {seed}: return {b['return']:.1f} over {b['agent_steps']} agent steps; pole upright (cos > 0.9) "
            f"{b['upright']:.0%} of them, below horizontal {b['below_horizontal']:.0%}; median angular speed "
            f"{b['angular_speed']:.1f} rad/s; median cart distance from the centre {b['cart_distance']:.2f}; "
            f"about {b['net_turns']:.1f} net turns"
        )
        print("  cos(angle) every 10th agent step: " + " ".join(f"{c:+.2f}" for c in b["cosines"]))
        if args.actor:
            a = actor_saturation(model, b["observations"], seed=seed)
            print(
                f"  actor at these states (64 draws each): |u| > {SATURATED_U:g} in {a['saturated']:.1%} of draws, mean "
                f"action saturated (|a| > 0.99) at {a['mean_saturated']:.0%} of states, median std {a['median_std']:.3f}; "
                f"entropy estimate -log pi {a['entropy_epsilon']:+.3f} with SB3's log-determinant, "
                f"{a['entropy_exact']:+.3f} with the exact one"
            )
            c = critic_readout(model, b["observations"])
            print(
                f"  critic at these states: Q over 21 actions in [-1, 1] spreads by {c['spread']:.2f} "
                f"(median over states) around a best Q of {c['q']:.1f}; its latent: L1 norm {c['l1']:.1f} (median), "
                f"std across states {c['dim_std']:.3f} per dimension (mean), largest |z| {c['max_abs']:.2f}; "
                f"its encoder's LayerNorm gain {c['layer_norm_gain']:.2f} (mean |w|, 1 at the start); the action's share "
                f"of its first layer's input variance {c['action_share']:.2%}; its latent's gap per coordinate over a "
                f"permutation's pairs of these states {c['pair_gap']:.3f}"
            )
            scale = bisimulation_scale(model, b["rewards"])
            if scale is not None:
                print(
                    f"  its bisimulation loss ({scale['distance']}, c = {scale['discount']:g}) on this episode's rewards: "
                    f"reward term {scale['reward_term']:.3f} over a permutation's pairs, a target of {scale['target']:.2f} at "
                    f"the fixed point: a gap per coordinate of {scale['gap']:.3f}, a LayerNorm gain of {scale['gain']:.2f}"
                )


if __name__ == "__main__":
    main()
