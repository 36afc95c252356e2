"""Where one gradient step's time goes: DBCSAC's fused step (and SB3 SAC's, for reference) under ``torch.profiler``,
by kind of operation and by phase of the step, per precision, at the authors' shapes.

The shapes are ``benchmarks/update_speed.py``'s (batch 128, 9x84x84 frame stacks, 6-d actions, DBCSAC hidden 1024,
probabilistic dynamics; SB3 SAC ``CnnPolicy`` with its defaults), sampling from a replay buffer filled with random
transitions. Each contender takes ``--warmup`` steps, then ``--steps`` profiled ones; the tables give milliseconds
per step (the profiler's self CPU time, which adds a little overhead to small operations) and the share of each part.

Kinds of operation (by ATen name): convolutions forward and backward; matrix products (the Linear layers: latent
heads, actor and critic MLPs, objective heads; forward and backward); optimizer kernels; casts and copies (dtype
conversions, layout changes, ``clone``); the augmentation's gather; everything else (activations, normalisation,
losses, elementwise arithmetic, reductions). Phases (DBCSAC only, by ``record_function`` wrappers put around its
methods by this script): the critic's forward and TD target, the objective's forward, the backward passes and
optimizer steps of critic, encoder and objective, the actor and temperature update, the target updates.

``--isa NAME`` runs the same profile again in a fresh process with ``ONEDNN_MAX_CPU_ISA=NAME`` (oneDNN reads it once
at start-up), e.g. ``AVX512_CORE_BF16`` to see a CPU with AVX512-BF16 but without AMX, and prints both side by side.

Run: ``python benchmarks/step_profile.py --isa AVX512_CORE_BF16`` (``--quick`` for a smoke run at 48 px).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure
from torch.profiler import ProfilerActivity, profile, record_function

from sb3_dbc import DBCSAC
from sb3_dbc.common.precision import autocast, bf16_supported
from sb3_dbc.experiments.benchmark_cli import describe_machine
from sb3_dbc.experiments.timing import ShapesOnlyEnv, add_allocator_argument, fill_buffer, run_child, use_allocator

KINDS = ("convolutions forward", "convolutions backward", "matrix products", "optimizers", "casts and copies", "gather")
PHASES = ("critic forward and target", "objective forward", "backward and steps", "actor and temperature", "targets")


def kind_of(name: str) -> str:
    """The kind of an ATen operation, by name."""
    if name in ("aten::mkldnn_convolution", "aten::_convolution", "aten::convolution") or "conv2d" in name:
        return "convolutions forward"
    if "convolution_backward" in name:
        return "convolutions backward"
    if name in ("aten::addmm", "aten::mm", "aten::bmm", "aten::matmul", "aten::linear", "aten::baddbmm"):
        return "matrix products"
    if "adam" in name.lower() or name.startswith("aten::_foreach") or "Optimizer" in name:
        return "optimizers"
    if name in ("aten::copy_", "aten::_to_copy", "aten::to", "aten::clone", "aten::contiguous"):
        return "casts and copies"
    if name == "aten::gather":
        return "gather"
    return "other"


def _wrap(obj: Any, method: str, label: str) -> None:
    original = getattr(obj, method)

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with record_function(label):
            return original(*args, **kwargs)

    setattr(obj, method, wrapped)


def build(args: argparse.Namespace) -> dict[str, Any]:
    env = ShapesOnlyEnv(9, args.image_size, 6)
    common = dict(buffer_size=args.transitions, batch_size=args.batch_size, replay_buffer_class=ReplayBuffer)
    contenders: dict[str, Any] = {"SB3 SAC CnnPolicy": SAC("CnnPolicy", env, learning_starts=0, seed=0, **common)}
    precisions = ["float32"] + (["bf16"] if bf16_supported("cpu") else [])
    for precision in precisions:
        model = DBCSAC("CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), precision=precision, **common)
        # The phases, for the by-phase table (the step itself is unchanged).
        _wrap(model, "_soft_td_target", "critic forward and target")
        _wrap(model, "_critic_loss", "critic forward and target")
        _wrap(model, "_objective_step", "objective forward")
        _wrap(model, "_critic_and_encoder_steps", "backward and steps")
        _wrap(model, "_update_actor_and_alpha", "actor and temperature")
        _wrap(model, "_update_targets", "targets")
        contenders[f"DBCSAC fused, {precision}"] = model
    if bf16_supported("cpu"):
        contenders["SB3 SAC CnnPolicy, bf16 autocast"] = SAC("CnnPolicy", env, learning_starts=0, seed=0, **common)
    rng = np.random.default_rng(0)
    for model in contenders.values():
        fill_buffer(model.replay_buffer, args.transitions, rng)
        model.set_logger(configure(folder=None, format_strings=[]))
    return contenders


def profile_contender(name: str, model: Any, args: argparse.Namespace) -> dict[str, Any]:
    bf16 = name.endswith("bf16 autocast")

    def steps(n: int) -> None:
        with autocast(model.device, bf16):
            model.train(gradient_steps=n, batch_size=args.batch_size)

    steps(args.warmup)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        steps(args.steps)
    kinds: dict[str, float] = defaultdict(float)
    phases: dict[str, float] = defaultdict(float)
    total = 0.0
    for event in prof.key_averages():
        if event.key in PHASES:
            phases[event.key] += event.cpu_time_total / 1000 / args.steps
        elif event.key.startswith("aten::") or "Optimizer" in event.key:
            ms = event.self_cpu_time_total / 1000 / args.steps
            kinds[kind_of(event.key)] += ms
            total += ms
    return {"total": total, "kinds": dict(kinds), "phases": dict(phases)}


def run(args: argparse.Namespace) -> dict[str, Any]:
    th.set_num_threads(args.threads)
    return {name: profile_contender(name, model, args) for name, model in build(args).items()}


def print_tables(columns: dict[str, dict[str, Any]]) -> None:
    """One table by kind of operation (every contender) and one by phase (DBCSAC), a column per ISA setting."""
    settings = list(columns)
    names = list(columns[settings[0]])
    header = "".join(f" | {setting:>24s}" for setting in settings)
    print(f"\nBy kind of operation: ms per step (share of the step){''}")
    for name in names:
        print(f"\n{name}\n{'part':28s}{header}")
        for part in (*KINDS, "other", "total"):
            cells = []
            for setting in settings:
                entry = columns[setting][name]
                ms = entry["total"] if part == "total" else entry["kinds"].get(part, 0.0)
                cells.append(f"{ms:9.1f} ({ms / entry['total']:5.1%})")
            print(f"{part:28s}" + "".join(f" | {cell:>24s}" for cell in cells))
    for name in names:
        if not columns[settings[0]][name]["phases"]:
            continue
        print(f"\nBy phase, {name}: ms per step (inclusive)\n{'phase':28s}{header}")
        for phase in PHASES:
            cells = [f"{columns[setting][name]['phases'].get(phase, 0.0):9.1f}" for setting in settings]
            print(f"{phase:28s}" + "".join(f" | {cell:>24s}" for cell in cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--hidden", type=int, default=1024)
    parser.add_argument("--transitions", type=int, default=300)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--isa", default=None, help="also profile under ONEDNN_MAX_CPU_ISA=ISA (a fresh process)")
    add_allocator_argument(parser)
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # the child's output
    parser.add_argument("--quick", action="store_true", help="smoke run: 48 px, batch 16, hidden 64, one step")
    args = parser.parse_args()
    if args.quick:
        args.image_size, args.batch_size, args.hidden, args.transitions, args.warmup, args.steps = 48, 16, 64, 40, 1, 1
    use_allocator(args.allocator)
    if args.json:
        print(json.dumps(run(args)))
        return
    print(
        f"torch {th.__version__}, {args.threads} thread(s), {args.allocator} malloc, {describe_machine()}; "
        f"batch {args.batch_size}, obs 9x"
        f"{args.image_size}x{args.image_size}, 6-d actions, DBCSAC hidden {args.hidden}; {args.steps} profiled steps"
    )
    default = os.environ.get("ONEDNN_MAX_CPU_ISA", "default ISA")
    columns = {default: run(args)}
    if args.isa:
        columns[f"ONEDNN_MAX_CPU_ISA={args.isa}"] = run_child(
            __file__, [*sys.argv[1:], "--json"], {"ONEDNN_MAX_CPU_ISA": args.isa}
        )
    print_tables(columns)


if __name__ == "__main__":
    main()
