"""Does bfloat16 mixed precision learn like float32? DBCSAC ``precision="bf16"`` vs ``"float32"`` from pixels.

1. **Losses over the first updates** (one seed): the same DBCSAC in both precisions, updated side by side on the
   same batches and random draws (the float32 model collects the data), logs the bisimulation, transition and critic
   losses of every update; printed as means over blocks of updates, with the ratio of the bf16 losses to the
   float32 ones and the correlation of the per-update values.
2. **Final returns** (``--seeds``, default 3): cartpole-swingup from 32x32 pixels, no distractor, action repeat 8,
   4000 agent steps, the CPU-scale hyperparameters of :mod:`sb3_dbc.experiments.sweep` (the pixel setting of
   ``benchmarks/distractor_control.py``), 10-episode deterministic evaluation. Prints each precision's mean and
   standard error, the ratio of the means and whether they are within one standard error of each other (the
   difference against the standard error of the difference, ``sqrt(se_a^2 + se_b^2)``).

The state-vector check is ``python benchmarks/learn_state.py --algos dbc dbc_bf16``. Both need a CPU with AMX or
AVX512-BF16 (or a CUDA GPU with bf16, ``--device cuda``).

Run: ``python benchmarks/precision_parity.py`` (6 runs, 2 workers; resumable: finished runs are kept in
``benchmarks/output/precision_parity/``); ``--quick`` for a smoke run; ``--skip-losses`` / ``--skip-returns``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_dbc.common.stats import format_mean_sem, mean_and_sem
from sb3_dbc.experiments.sweep import CPU_MODEL_KWARGS, METHOD_LABELS, RunSpec, add_common_arguments, run_sweep

OUTPUT = Path(__file__).resolve().parent / "output" / "precision_parity"
LOSS_KEYS = ("bisim_loss", "transition_loss", "critic_loss")
ENV_KWARGS = {"action_repeat": 8, "render_quality": "fast", "distractor": "none"}


def track_losses(updates: int, seed: int, image_size: int, block: int) -> str:
    """Train float32 and bf16 DBCSAC side by side on the same batches; return the loss table."""
    import copy

    import torch as th
    from stable_baselines3.common.logger import configure

    from sb3_dbc import DBCSAC, make_dmc_env

    th.set_num_threads(2)
    models = {}
    for precision in ("float32", "bf16"):
        env = make_dmc_env("cartpole", "swingup", image_size=image_size, seed=seed, **ENV_KWARGS)
        kwargs = copy.deepcopy(CPU_MODEL_KWARGS)
        models[precision] = DBCSAC("CnnPolicy", env, seed=seed, buffer_size=updates + 1000, precision=precision, **kwargs)
    # The float32 model collects the data (one environment step per update); both then update on the same batch and
    # the same random draws (permutation, reparameterisation), so the losses differ by precision alone.
    reference, other = models["float32"], models["bf16"]
    reference.learn(reference.learning_starts)
    reference.gradient_steps = 0  # learn() below only collects; the updates are made here
    other.replay_buffer = reference.replay_buffer
    other.set_logger(configure(folder=None, format_strings=[]))
    losses: dict[str, dict[str, list[float]]] = {p: {k: [] for k in LOSS_KEYS} for p in models}
    for _ in range(updates):
        reference.learn(1, reset_num_timesteps=False)
        state = th.random.get_rng_state(), np.random.get_state()
        reference.train(gradient_steps=1, batch_size=reference.batch_size)
        th.random.set_rng_state(state[0])
        np.random.set_state(state[1])
        other.train(gradient_steps=1, batch_size=other.batch_size)
        for precision, model in models.items():
            for key in LOSS_KEYS:
                losses[precision][key].append(model.logger.name_to_value[f"train/{key}"])
    lines = [f"Losses over the first {updates} updates (seed {seed}), means over blocks of {block} updates:", ""]
    lines.append("| updates | " + " | ".join(f"{k} f32 | {k} bf16 | ratio" for k in LOSS_KEYS) + " |")
    lines.append("|---" * (1 + 3 * len(LOSS_KEYS)) + "|")
    for start in range(0, updates, block):
        cells = []
        for key in LOSS_KEYS:
            a = float(np.mean(losses["float32"][key][start : start + block]))
            b = float(np.mean(losses["bf16"][key][start : start + block]))
            cells.append(f"{a:.4f} | {b:.4f} | {b / a if a else math.nan:.3f}")
        lines.append(f"| {start}-{min(start + block, updates) - 1} | " + " | ".join(cells) + " |")
    corr = {key: float(np.corrcoef(losses["float32"][key], losses["bf16"][key])[0, 1]) for key in LOSS_KEYS if updates > 2}
    lines.append("")
    lines.append(
        "Correlation of the per-update losses, float32 vs bf16: " + ", ".join(f"{k} {v:.3f}" for k, v in corr.items())
    )
    return "\n".join(lines)


def make_specs(args: argparse.Namespace) -> list[RunSpec]:
    return [
        RunSpec(
            method=method,
            domain="cartpole",
            task="swingup",
            seed=seed,
            steps=args.steps,
            folder=str(Path(args.output) / f"{method}_seed{seed}"),
            env_kwargs={"image_size": args.image_size, **ENV_KWARGS},
            eval_freq=500,
            eval_episodes=5,
            final_episodes=10,
        )
        for seed in args.seeds
        for method in ("dbcsac", "dbcsac_bf16")
    ]


def summarize_returns(results: list[dict[str, Any]], wall_minutes: float) -> str:
    by_method: dict[str, list[dict[str, Any]]] = {}
    for result in results:
        by_method.setdefault(result["spec"]["method"], []).append(result)
    lines = ["| precision | final returns | mean ± SE | train minutes per run |", "|---|---|---|---|"]
    stats = {}
    for method, runs in by_method.items():
        returns = [r["final_return"] for r in runs]
        stats[method] = mean_and_sem(returns)
        minutes = np.mean([r["train_seconds"] / 60 for r in runs]) if all("train_seconds" in r for r in runs) else math.nan
        lines.append(
            f"| {METHOD_LABELS[method]} | {', '.join(f'{x:.1f}' for x in returns)} | {format_mean_sem(*stats[method])} "
            f"| {minutes:.1f} |"
        )
    (mean_a, se_a), (mean_b, se_b) = stats["dbcsac"], stats["dbcsac_bf16"]
    se_diff = math.sqrt(se_a**2 + se_b**2)
    within = abs(mean_b - mean_a) <= se_diff
    lines += [
        "",
        f"bf16 / float32 mean final return: {mean_b / mean_a:.3f}",
        f"difference {mean_b - mean_a:+.1f}, standard error of the difference {se_diff:.1f}: "
        f"{'within' if within else 'NOT within'} one standard error",
        f"wall time of the sweep: {wall_minutes:.1f} min",
    ]
    return "\n".join(lines)


def report(result: dict[str, Any]) -> str:
    spec = result["spec"]
    return f"{spec['method']:>12} seed {spec['seed']}: final return {result['final_return']:6.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_arguments(parser, steps=4000, output=OUTPUT)
    parser.add_argument("--loss-updates", type=int, default=1000, help="updates of the loss comparison")
    parser.add_argument("--loss-block", type=int, default=100, help="updates per row of the loss table")
    parser.add_argument("--skip-losses", action="store_true")
    parser.add_argument("--skip-returns", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps, args.loss_updates, args.loss_block = args.seeds[:2], 600, 60, 20
        args.output = str(Path(args.output) / "quick")
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    texts = []
    if not args.skip_losses:
        start = time.perf_counter()
        text = track_losses(args.loss_updates, args.seeds[0], args.image_size, args.loss_block)
        text += f"\nwall time: {(time.perf_counter() - start) / 60:.1f} min"
        print(text, flush=True)
        texts.append(text)
    if not args.skip_returns:
        start = time.perf_counter()
        results = run_sweep(make_specs(args), args.workers, report)
        text = summarize_returns(results, (time.perf_counter() - start) / 60)
        print(text)
        texts.append(text)
        (output / "summary.json").write_text(json.dumps({"args": vars(args), "results": results}, indent=2))
    (output / "summary.md").write_text("\n\n".join(texts) + "\n")


if __name__ == "__main__":
    main()
