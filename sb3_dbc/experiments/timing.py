"""Milliseconds per gradient step of several models on the same batch shapes (``benchmarks/update_speed.py``,
``baselines_speed.py``).

The models sample from SB3 replay buffers (``ReplayBuffer``) filled directly with random transitions
(:func:`fill_buffer`, spaces from :class:`ShapesOnlyEnv`), so only the update is timed. :func:`time_train_steps`
interleaves the contenders in every round, so that load changes on a shared machine hit them alike;
:func:`print_timings` prints the medians and their ratio to a baseline contender, the figure to quote.

Settings that a process reads once (oneDNN's ``ONEDNN_MAX_CPU_ISA``, the C library's allocator,
:mod:`sb3_dbc.common.allocator`) cannot be switched inside one process, so :func:`timing_main` times each setting in
a fresh process of the same script (:func:`run_child`) and prints their tables and ratios side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

__all__ = [
    "ShapesOnlyEnv",
    "fill_buffer",
    "parse_timing_arguments",
    "print_timings",
    "run_child",
    "time_train_steps",
    "timing_main",
]

#: ``--allocator`` choices: glibc's malloc as sb3-dbc's command line and sweeps tune it, or glibc's defaults.
ALLOCATORS = ("tuned", "default")


def add_allocator_argument(parser: argparse.ArgumentParser) -> None:
    """``--allocator {tuned,default}`` (default tuned) for a script that runs one allocator setting."""
    parser.add_argument(
        "--allocator",
        choices=ALLOCATORS,
        default="tuned",
        help="glibc's malloc as the sb3-dbc command line and sweeps run it (tuned, sb3_dbc.common.allocator) or its defaults",
    )


def use_allocator(allocator: str) -> None:
    """Apply an ``--allocator`` choice to this process (``"default"`` leaves glibc's malloc as it is)."""
    if allocator == "tuned":
        from sb3_dbc.common.allocator import tune_cpu_allocator

        tune_cpu_allocator()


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
    parser.add_argument(
        "--isa", default=None, help="also time under ONEDNN_MAX_CPU_ISA=ISA, e.g. AVX512_CORE_BF16 (a CPU without AMX)"
    )
    parser.add_argument(
        "--allocator",
        choices=(*ALLOCATORS, "both"),
        default="both",
        help="glibc's malloc tuned as sb3-dbc's CLI and sweeps run it (sb3_dbc.common.allocator), its defaults, or "
        "both side by side (default)",
    )
    parser.add_argument("--child-json", action="store_true", help=argparse.SUPPRESS)  # one setting's timings as JSON
    extra(parser)
    args = parser.parse_args(None if argv is None else list(argv))
    if args.quick:
        args.image_size, args.rounds, args.steps, args.transitions = 48, 2, 2, 200
    if args.threads is not None:
        th.set_num_threads(args.threads)
    if args.child_json and args.allocator not in ALLOCATORS:
        parser.error(f"a timing child takes one allocator ({', '.join(ALLOCATORS)}), not {args.allocator!r}")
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
    from sb3_dbc.experiments.benchmark_cli import describe_machine

    print(
        f"torch {th.__version__}, {th.get_num_threads()} threads, {describe_machine()}, "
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


def run_child(script: str, argv: Sequence[str], env: dict[str, str] | None = None) -> Any:
    """Run ``script`` with ``argv`` in a fresh Python process (with ``env`` added to the environment) and return the
    JSON value its last line of output holds. A failing child raises ``RuntimeError`` with its stderr's tail."""
    completed = subprocess.run(
        [sys.executable, script, *argv], env={**os.environ, **(env or {})}, capture_output=True, text=True
    )
    if completed.returncode != 0:
        raise RuntimeError(f"{Path(script).name} {' '.join(argv)} failed:\n{completed.stderr[-3000:]}")
    *printed, result = completed.stdout.strip().splitlines()
    if printed:
        print("\n".join(printed))  # what the child printed besides its result
    return json.loads(result)


def timing_settings(args: argparse.Namespace) -> list[tuple[str, dict[str, str], str]]:
    """The settings to time, each ``(label, environment additions, allocator)``: the ISA the process has (and
    ``--isa``'s), each with the allocators of ``--allocator``."""
    default_isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "default ISA")
    isas: list[tuple[str, dict[str, str]]] = [(default_isa, {})]
    if args.isa:
        isas.append((args.isa, {"ONEDNN_MAX_CPU_ISA": args.isa}))
    allocators = ALLOCATORS if args.allocator == "both" else (args.allocator,)
    return [(f"{isa}, {allocator} malloc", env, allocator) for isa, env in isas for allocator in allocators]


def timing_main(
    measure: Callable[[argparse.Namespace], dict[str, list[float]]],
    baseline_name: str,
    model_note: Callable[[argparse.Namespace], str],
    script: str,
    description: str,
    steps: int,
    transitions: int,
    extra: Callable[[argparse.ArgumentParser], Any] = lambda _: None,
    argv: Sequence[str] | None = None,
    first_setting_only: Sequence[str] = (),
) -> dict[str, dict[str, list[float]]]:
    """A timing script's ``main``: each setting of :func:`timing_settings` timed by ``measure`` in a fresh process of
    ``script``, its table printed, then the ratios of every setting side by side.

    :param measure: builds the contenders from the arguments and returns :func:`time_train_steps`' timings.
    :param baseline_name: the contender the ratios are to.
    :param model_note: the arguments -> the models' description in the table's header.
    :param script: the script's file (``__file__``), run again for each setting.
    :param first_setting_only: flags (without values) passed to the first setting's process only, e.g. one that prints
        what does not depend on the setting.
    :return: the timings per setting (in a child process, the one setting it timed, also printed as JSON).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_timing_arguments(description, steps, transitions, extra, argv)
    if args.child_json:
        use_allocator(args.allocator)
        per_step = measure(args)
        print(json.dumps(per_step))
        return {args.allocator: per_step}
    results: dict[str, dict[str, list[float]]] = {}
    for index, (label, env, allocator) in enumerate(timing_settings(args)):
        child_argv = argv if index == 0 else [arg for arg in argv if arg not in first_setting_only]
        # The child's later flags win: it times this one setting.
        results[label] = run_child(script, [*child_argv, "--child-json", "--allocator", allocator], env)
        isa = env.get("ONEDNN_MAX_CPU_ISA")
        print(f"\n{label}{f' (ONEDNN_MAX_CPU_ISA={isa})' if isa else ''}:")
        print_timings(results[label], baseline_name, args, model_note(args))
    if len(results) > 1:
        print_ratios_side_by_side(results, baseline_name)
    return results


def print_ratios_side_by_side(results: dict[str, dict[str, list[float]]], baseline_name: str) -> None:
    """One row per contender: its median ms/step and ratio to ``baseline_name`` under each setting."""
    labels = list(results)
    names = list(results[labels[0]])
    width = max(len(name) for name in names) + 2
    columns = [max(len(label), 18) for label in labels]
    print(f"\nmedian ms/step (ratio to {baseline_name}), each setting in its own process:")
    print(f"{'contender':<{width}}" + "".join(f" {label:>{column}}" for label, column in zip(labels, columns, strict=True)))
    for name in names:
        cells = []
        for label, column in zip(labels, columns, strict=True):
            per_step = results[label]
            median = statistics.median(per_step[name])
            cells.append(f" {f'{median:.1f} ({median / statistics.median(per_step[baseline_name]):.2f})':>{column}}")
        print(f"{name:<{width}}" + "".join(cells))
