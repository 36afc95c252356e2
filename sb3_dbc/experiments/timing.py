"""Milliseconds per gradient step of several models on the same batch shapes (``benchmarks/update_speed.py``,
``baselines_speed.py``).

The models sample from SB3 replay buffers (``ReplayBuffer``) filled directly with random transitions
(:func:`fill_buffer`, spaces from :class:`ShapesOnlyEnv`), so only the update is timed. :func:`time_train_steps`
interleaves the contenders in every round, so that load changes on a shared machine hit them alike;
:func:`print_timings` prints the medians and their ratio to a baseline contender, the figure to quote.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

__all__ = ["ShapesOnlyEnv", "fill_buffer", "parse_timing_arguments", "print_timings", "time_train_steps"]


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
    """Write ``n`` random transitions straight into a one-env SB3 ``ReplayBuffer`` (no env steps)."""
    obs_shape, action_dim = buffer.obs_shape, buffer.action_dim
    buffer.observations[:n] = rng.integers(0, 256, (n, 1, *obs_shape), dtype=np.uint8)
    buffer.next_observations[:n] = rng.integers(0, 256, (n, 1, *obs_shape), dtype=np.uint8)
    buffer.actions[:n] = rng.uniform(-1, 1, (n, 1, action_dim)).astype(np.float32)
    buffer.rewards[:n] = rng.uniform(0, 1, (n, 1)).astype(np.float32)
    buffer.pos = n


def parse_timing_arguments(
    description: str,
    steps: int,
    transitions: int,
    extra: Callable[[argparse.ArgumentParser], Any] = lambda _: None,
    argv: Sequence[str] | None = None,
) -> argparse.Namespace:
    """Parse the arguments every update-timing benchmark takes (shapes, rounds, threads, device, ``--quick``).

    :param description: the script's help text.
    :param steps: default timed gradient steps per contender and round.
    :param transitions: default random transitions in the replay buffer.
    :param extra: adds the script's own arguments to the parser.
    :param argv: the arguments (default: ``sys.argv[1:]``).
    :return: the arguments; ``--quick`` shrinks the images, rounds, steps and transitions; ``--threads`` is applied.
    """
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
    args = parser.parse_args(None if argv is None else list(argv))
    if args.quick:
        args.image_size, args.rounds, args.steps, args.transitions = 48, 2, 2, 200
    if args.threads is not None:
        th.set_num_threads(args.threads)
    return args


def time_train_steps(contenders: dict[str, Any], args: argparse.Namespace) -> dict[str, list[float]]:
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
