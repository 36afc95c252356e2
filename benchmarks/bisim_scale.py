"""How far apart the bisimulation loss asks latents to be, against what a tanh or a LayerNorm latent can give.

The loss pulls each pair's latent distance towards ``gap(r_i, r_j) + c * W(successors)``; over random pairs of a
stationary stream its fixed point has the mean distance ``E[gap] / (1 - c)`` (:mod:`sb3_dbc.analysis.metric_scale`).
This script measures ``E[gap]`` over the loss's pairs (each agent step against a random permutation) from the rewards
of uniform random actions, the seed steps every method here starts from, for each action repeat, and prints for
each bisimulation discount ``c`` and each form of the loss:

* ``target``: the mean distance at the fixed point, in the loss's own units;
* ``gap per coordinate``: the ``|z_ik - z_jk|`` every coordinate needs for that distance (the authors' per-coordinate
  smooth-L1 asks it of each coordinate, the paper's Eq. 4 L1 spreads it over the ``--latent-dim`` coordinates);
* ``LayerNorm gain``: the gain at which uncorrelated normalised coordinates lie that far apart (1 at the start);
* whether a tanh latent can give it at all: each coordinate's gap is at most 2 (a smooth-L1 of 1.5).

Rewards here are summed over the action repeat, as the replay buffer holds them: the PlaNet benchmark's repeat of 8
on cartpole sums four times as many rewards per agent step as the DBC authors' repeat of 2 (and a random action held
for 8 steps swings the pole further). The gaps of a learned policy are larger once it
reaches the rewarding states; this is the scale at the start of training.

Run: ``python benchmarks/bisim_scale.py`` (cartpole-swingup, action repeats 8 and 2, c in 0.5, 0.9, 0.99; about 10 s);
``--task cheetah-run --action-repeats 4``; ``--quick`` for one episode.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_dbc.analysis.metric_scale import latent_scale, pair_reward_gaps, random_action_rewards
from sb3_dbc.losses import DBC_LOSS_FORMS

#: The largest gap of one tanh coordinate, ``|tanh(a) - tanh(b)| < 2``.
TANH_COORDINATE_GAP = 2.0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="cartpole-swingup", help="DOMAIN-TASK of the dm-control suite")
    parser.add_argument("--action-repeats", type=int, nargs="+", default=[8, 2])
    parser.add_argument("--discounts", type=float, nargs="+", default=[0.5, 0.9, 0.99])
    parser.add_argument("--distances", nargs="+", choices=DBC_LOSS_FORMS, default=["smooth_l1_per_dim", "l1"])
    parser.add_argument("--latent-dim", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=10, help="random-action episodes per action repeat")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="one episode per action repeat")
    args = parser.parse_args(argv)
    if args.task.count("-") != 1:
        parser.error(f"--task must be DOMAIN-TASK (e.g. cartpole-swingup), got {args.task!r}")
    if args.quick:
        args.episodes = 1
    return args


def scale_rows(rewards: np.ndarray, args: argparse.Namespace) -> list[str]:
    """One line per (loss form, discount): the fixed point's distance and what a latent needs to give it."""
    rows = []
    for distance in args.distances:
        for discount in args.discounts:
            scale = latent_scale(rewards, discount, distance=distance, latent_dim=args.latent_dim, seed=args.seed)
            gap = scale["gap"]
            tanh = "yes" if gap < TANH_COORDINATE_GAP else f"no ({gap / TANH_COORDINATE_GAP:.2f}x its bound)"
            rows.append(
                f"  {distance:<18} c={discount:<5} reward term {scale['reward_term']:7.3f}  target {scale['target']:8.2f}  "
                f"gap per coordinate {gap:7.3f}  LayerNorm gain {scale['gain']:7.2f}  tanh can give it: {tanh}"
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    domain, task = args.task.split("-")
    start = time.perf_counter()
    print(
        f"{args.task}, uniform random actions, {args.episodes} episode(s) per action repeat, seed {args.seed}; pairs: "
        f"each agent step against a random permutation; latent of {args.latent_dim} coordinates"
    )
    for repeat in args.action_repeats:
        rewards = random_action_rewards(domain, task, action_repeat=repeat, episodes=args.episodes, seed=args.seed)
        gaps = pair_reward_gaps(rewards, distance="l1", seed=args.seed)
        print(
            f"action repeat {repeat}: {rewards.size} agent steps, reward per agent step mean {rewards.mean():.3f} "
            f"(max {rewards.max():.3f}); |r_i - r_j| mean {gaps.mean():.3f}, 90th percentile "
            f"{np.quantile(gaps, 0.9):.3f}, max {gaps.max():.3f}"
        )
        print("\n".join(scale_rows(rewards, args)))
    print(f"wall time {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
