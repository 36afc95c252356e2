"""Milliseconds per gradient step: DBCSAC vs SB3 SAC ``CnnPolicy`` on the same batch shapes, in one run.

DBCSAC runs the authors' configuration (batch 128, hidden 1024, probabilistic dynamics, 6-d actions, 9x84x84
frame stacks); SB3 SAC runs its ``CnnPolicy`` defaults (NatureCNN, [256, 256]) on the same batch size and shapes.
Both sample from an SB3 ``ReplayBuffer`` filled directly with random transitions, so only the update differs.
Rounds interleave the contenders (SAC, DBCSAC fused, DBCSAC sequential, ...) so that load changes on a shared
machine hit them alike; the ratio of medians is the figure to quote.

Run: ``python benchmarks/update_speed.py`` (``--quick`` for a smaller smoke run).
"""

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure

from sb3_dbc import DBCSAC


class ShapesOnlyEnv(gym.Env):
    """Declares the spaces; never stepped (the replay buffer is filled directly)."""

    def __init__(self, channels: int, size: int, action_dim: int) -> None:
        self.observation_space = spaces.Box(0, 255, (channels, size, size), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def fill_buffer(buffer: ReplayBuffer, n: int, rng: np.random.Generator) -> None:
    obs_shape, action_dim = buffer.obs_shape, buffer.action_dim
    buffer.observations[:n] = rng.integers(0, 256, (n, 1, *obs_shape), dtype=np.uint8)
    buffer.next_observations[:n] = rng.integers(0, 256, (n, 1, *obs_shape), dtype=np.uint8)
    buffer.actions[:n] = rng.uniform(-1, 1, (n, 1, action_dim)).astype(np.float32)
    buffer.rewards[:n] = rng.uniform(0, 1, (n, 1)).astype(np.float32)
    buffer.pos = n


def parse_timing_arguments(
    description: str, steps: int, transitions: int, extra: Callable[[argparse.ArgumentParser], Any] = lambda _: None
) -> argparse.Namespace:
    """Parse the arguments every update-timing benchmark takes (shapes, rounds, threads, device, ``--quick``)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--channels", type=int, default=9, help="3 RGB frames stacked")
    parser.add_argument("--action-dim", type=int, default=6)
    parser.add_argument("--hidden", type=int, default=1024, help="DBCSAC actor/critic MLP width")
    parser.add_argument("--steps", type=int, default=steps, help="timed gradient steps per contender and round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--transitions", type=int, default=transitions, help="random transitions in the replay buffer")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--quick", action="store_true", help="smoke run: 48x48 images, 2 rounds of 2 steps")
    extra(parser)
    args = parser.parse_args()
    if args.quick:
        args.image_size, args.rounds, args.steps, args.transitions = 48, 2, 2, 200
    if args.threads is not None:
        th.set_num_threads(args.threads)
    return args


def main() -> None:
    args = parse_timing_arguments(
        __doc__,
        steps=5,
        transitions=600,
        extra=lambda parser: parser.add_argument(
            "--sac-hidden", type=int, default=None, help="also time SB3 SAC with this MLP width"
        ),
    )

    env = ShapesOnlyEnv(args.channels, args.image_size, args.action_dim)
    common = dict(
        buffer_size=args.transitions, batch_size=args.batch_size, replay_buffer_class=ReplayBuffer, device=args.device
    )
    contenders = {
        "SB3 SAC CnnPolicy": SAC("CnnPolicy", env, learning_starts=0, seed=0, **common),
        "DBCSAC fused": DBCSAC(
            "CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), update_order="fused", **common
        ),
        "DBCSAC sequential": DBCSAC(
            "CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), update_order="sequential", **common
        ),
    }
    if args.sac_hidden:
        contenders[f"SB3 SAC CnnPolicy [{args.sac_hidden}]*2"] = SAC(
            "CnnPolicy", env, learning_starts=0, seed=0, policy_kwargs=dict(net_arch=[args.sac_hidden] * 2), **common
        )
    rng = np.random.default_rng(0)
    for model in contenders.values():
        fill_buffer(model.replay_buffer, args.transitions, rng)
        model.set_logger(configure(folder=None, format_strings=[]))
        model.train(gradient_steps=2, batch_size=args.batch_size)  # warm-up: allocator, oneDNN primitives

    per_step = time_train_steps(contenders, args)
    print_timings(per_step, "SB3 SAC CnnPolicy", args, f"DBCSAC hidden {args.hidden}")


def time_train_steps(contenders: dict, args: argparse.Namespace) -> dict[str, list[float]]:
    """Milliseconds per gradient step of each model's ``train()``, rounds interleaving the contenders."""
    per_step: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(args.rounds):
        for name, model in contenders.items():
            start = time.perf_counter()
            model.train(gradient_steps=args.steps, batch_size=args.batch_size)
            if args.device != "cpu":
                th.cuda.synchronize()  # CUDA kernels run asynchronously: wait before reading the clock
            per_step[name].append((time.perf_counter() - start) / args.steps * 1000)
    return per_step


def print_timings(per_step: dict[str, list[float]], baseline_name: str, args: argparse.Namespace, model_note: str) -> None:
    """Print the machine, the shapes, and each contender's median/min ms per step and ratio to ``baseline_name``."""
    print(
        f"torch {th.__version__}, {th.get_num_threads()} threads, {platform.processor() or platform.machine()}, "
        f"device {args.device}; batch {args.batch_size}, obs {args.channels}x{args.image_size}x{args.image_size}, "
        f"{args.action_dim}-d actions, {model_note}; {args.rounds} rounds x {args.steps} steps"
    )
    baseline = statistics.median(per_step[baseline_name])
    ratio_header = f"ratio to {baseline_name}"
    width = max(len(name) for name in per_step) + 2
    print(f"{'contender':<{width}} {'median ms/step':>15} {'min ms/step':>12} {ratio_header:>{len(ratio_header) + 2}}")
    for name, times in per_step.items():
        median = statistics.median(times)
        print(f"{name:<{width}} {median:>15.1f} {min(times):>12.1f} {median / baseline:>{len(ratio_header) + 2}.2f}")


if __name__ == "__main__":
    main()
