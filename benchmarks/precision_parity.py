"""Does bfloat16 mixed precision learn like float32? ``precision="bf16"`` vs ``"float32"`` from pixels.

1. **Losses over the first updates** (one seed): the same DBCSAC (or ``--loss-method``) in float32, in bf16, and
   in float32 from weights perturbed by one part in a million (the yardstick: how far float32 drifts from
   rounding-size differences alone), updated side by side on the same batches and random draws (the float32 model
   collects the data); the bisimulation, transition and critic losses of every update, as means over blocks of
   updates, and per update the correlation with float32 and the mean absolute difference relative to float32's
   mean absolute value.
   ``--loss-method`` compares another method of the sweep module (``drq``: its critic loss, the one it logs every
   update) and ``--loss-scale planet`` at the PlaNet benchmark's hyperparameters (``benchmarks/planet100k.py``; with
   ``--image-size 84`` its observations too).
2. **Final returns** (``--seeds``, default 3): cartpole-swingup from 32x32 pixels, no distractor, action repeat 8,
   4000 agent steps, the CPU-scale hyperparameters of :mod:`sb3_dbc.experiments.methods` (the pixel setting of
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

from sb3_dbc.common.checks import check_choice, check_int
from sb3_dbc.common.stats import format_mean_sem, mean_and_sem
from sb3_dbc.experiments.benchmark_cli import add_common_arguments
from sb3_dbc.experiments.methods import (
    CPU_MODEL_KWARGS,
    METHOD_CLASSES,
    METHOD_KWARGS,
    METHOD_LABELS,
    PLANET_MODEL_KWARGS,
    make_model,
    merge_kwargs,
)
from sb3_dbc.experiments.pixel_run import RunSpec
from sb3_dbc.experiments.pool import run_sweep

OUTPUT = Path(__file__).resolve().parent / "output" / "precision_parity"
LOSS_KEYS = ("bisim_loss", "transition_loss", "critic_loss")
ENV_KWARGS = {"action_repeat": 8, "render_quality": "fast", "distractor": "none"}
LOSS_SCALES = ("cpu", "planet")


def track_losses(
    updates: int,
    seed: int,
    image_size: int,
    block: int,
    method: str = "dbcsac",
    scale: str = "cpu",
    threads: int = 2,
) -> str:
    """Update float32, bf16 and perturbed-float32 copies of ``method`` side by side on the same batches; return the
    loss tables.

    The perturbed float32 model starts from the float32 weights times ``1 + 1e-6 * noise``: how far two float32
    trainings drift apart from a difference of rounding size is the yardstick for the bf16 run's drift.

    :param updates: gradient steps compared.
    :param seed: seeds the models, the env and the perturbation.
    :param image_size: pixels per side.
    :param block: updates per row of the table.
    :param method: a method of :mod:`sb3_dbc.experiments.methods` (``dbcsac``, ``drq``, ...); the losses compared are
        those of :data:`LOSS_KEYS` it logs. A method with a first-step burst (``initial_update_burst``:
        ``dbcsac_authors``, 999 updates) makes it inside its first compared update, as in training, and that update's
        loss is the burst's mean.
    :param scale: ``"cpu"``, the sweep module's CPU-scale hyperparameters and fast renders; ``"planet"``, the PlaNet
        benchmark's (those of ``benchmarks/planet100k.py``: batch 128, hidden 1024 x 2, 1000 seed steps, default
        render quality).
    :param threads: torch threads.
    """
    import torch as th
    from stable_baselines3.common.logger import configure

    from sb3_dbc import make_dmc_env

    check_choice("method", method, list(METHOD_CLASSES))
    check_choice("scale", scale, LOSS_SCALES)
    updates, block = check_int("updates", updates, 1), check_int("block", block, 1)
    th.set_num_threads(check_int("threads", threads, 1))
    env_kwargs = {**ENV_KWARGS, "render_quality": "fast" if scale == "cpu" else "default"}
    scale_kwargs = {} if scale == "cpu" else PLANET_MODEL_KWARGS
    learning_starts = merge_kwargs(CPU_MODEL_KWARGS, METHOD_KWARGS.get(method, {}), scale_kwargs)["learning_starts"]
    models = {}
    for name, precision in (("float32", "float32"), ("bf16", "bf16"), ("float32 perturbed", "float32")):
        env = make_dmc_env("cartpole", "swingup", image_size=image_size, seed=seed, **env_kwargs)
        own = {"precision": precision, "buffer_size": updates + learning_starts}
        kwargs = merge_kwargs(scale_kwargs, own)
        spec = RunSpec(
            method=method, domain="cartpole", task="swingup", seed=seed, steps=updates, folder="", model_kwargs=kwargs
        )
        models[name] = make_model(spec, env)
    generator = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in models["float32 perturbed"].policy.parameters():
            p.mul_(1 + 1e-6 * th.randn(p.shape, generator=generator))
    # The float32 model collects the data (one environment step per update); all then update on the same batch and
    # the same random draws (permutation, reparameterisation, augmentation), so the losses differ by arithmetic alone.
    reference = models["float32"]
    reference.learn(reference.learning_starts)
    reference.gradient_steps = 0  # learn() below only collects; the updates are made here
    for model in models.values():
        if model is not reference:
            model.replay_buffer = reference.replay_buffer
            model.set_logger(configure(folder=None, format_strings=[]))
    losses: dict[str, dict[str, list[float]]] = {name: {} for name in models}
    for _ in range(updates):
        reference.learn(1, reset_num_timesteps=False)
        state = th.random.get_rng_state(), np.random.get_state()
        for model in models.values():
            th.random.set_rng_state(state[0])
            np.random.set_state(state[1])
            model.train(gradient_steps=1, batch_size=model.batch_size)
        for name, model in models.items():
            logged = model.logger.name_to_value
            for key in LOSS_KEYS:
                if f"train/{key}" in logged:
                    losses[name].setdefault(key, []).append(logged[f"train/{key}"])
    keys = [key for key in LOSS_KEYS if key in losses["float32"]]
    lines = [f"{METHOD_LABELS[method]}, {scale} scale, {image_size} px: losses over the first {updates} updates "]
    lines[0] += f"(seed {seed}), means over blocks of {block} updates:"
    header = " | ".join(f"{k} f32 | bf16 | f32 perturbed" for k in keys)
    lines += ["", f"| updates | {header} |", "|---" * (1 + 3 * len(keys)) + "|"]
    for start in range(0, updates, block):
        cells = [" | ".join(f"{np.mean(losses[name][key][start : start + block]):.4f}" for name in models) for key in keys]
        lines.append(f"| {start}-{min(start + block, updates) - 1} | " + " | ".join(cells) + " |")
    lines.append("")
    for other in ("bf16", "float32 perturbed"):
        stats = []
        for key in keys:
            a, b = np.asarray(losses["float32"][key]), np.asarray(losses[other][key])
            corr = float(np.corrcoef(a, b)[0, 1]) if updates > 2 else math.nan
            gap = float(np.mean(np.abs(b - a)) / np.mean(np.abs(a)))
            stats.append(f"{key} correlation {corr:.3f}, mean |difference| / mean |float32| {gap:.3f}")
        lines.append(f"{other} vs float32, per update: " + "; ".join(stats))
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
    parser.add_argument(
        "--loss-method", default="dbcsac", choices=list(METHOD_CLASSES), help="method of the loss comparison (dbcsac)"
    )
    parser.add_argument(
        "--loss-scale",
        default="cpu",
        choices=LOSS_SCALES,
        help="hyperparameters of the loss comparison: the CPU scale (default) or the PlaNet benchmark's",
    )
    parser.add_argument("--loss-threads", type=int, default=2, help="torch threads of the loss comparison")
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
        text = track_losses(
            args.loss_updates,
            args.seeds[0],
            args.image_size,
            args.loss_block,
            method=args.loss_method,
            scale=args.loss_scale,
            threads=args.loss_threads,
        )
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
