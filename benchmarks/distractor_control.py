"""Is DBC robust to distractors? DBCSAC (and with bisim discount 0.5) vs SAC (same encoder) vs reconstruction on
cartpole-swingup from pixels.

Three settings of the same task: no distractor, simple distractors (ideal-gas discs, grey, in place of the sky) and
natural video (the offline default: pans over photographs, grey, in place of the sky). Every method trains for the
same agent-step budget on the same seeds with the CPU-scale hyperparameters of :mod:`sb3_dbc.experiments.methods`
(small images, action repeat 8), is evaluated every ``--eval-freq`` agent steps on an env of the same setting (learning curves)
and, at the end, on ``--final-episodes`` episodes of a fresh env with the deterministic policy (final return).

The paper's claim (the DMC results figure ``fig:main_dmc_results`` and the appendix figures per setting):
with distractors, reconstruction degrades most, SAC's critic-trained encoder
degrades, and DBC keeps close to its distraction-free return. The summary prints the mean and standard error of
the final return per (setting, method), each method's ratio to SAC (the same encoder trained by the critic alone)
and each method's return under a distractor as a fraction of its own distraction-free return.

Methods: ``dbcsac``, ``dbcsac_c05`` (``bisim_discount=0.5``, the best bisimulation configuration of
``benchmarks/invariance_study.py``), ``sac`` and ``reconstruction``.

Run: ``python benchmarks/distractor_control.py`` (3 settings x 3 methods x 3 seeds x 4000 agent steps at 32x32:
62 min measured on a 2-core machine with 2 workers, see docs/results.md); ``--quick`` for a smoke run. Results land in
``benchmarks/output/distractor_control/`` next to this script (one folder per run with SB3's ``evaluations.npz``,
``learning_curves.png``, ``summary.md``, ``summary.json``); a rerun reuses finished runs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from sb3_dbc.common.stats import format_mean_sem, mean_and_sem
from sb3_dbc.experiments.benchmark_cli import add_common_arguments
from sb3_dbc.experiments.methods import METHOD_LABELS
from sb3_dbc.experiments.pixel_run import RunSpec
from sb3_dbc.experiments.pool import run_sweep
from sb3_dbc.plotting import plot_learning_curves
from sb3_dbc.zoo_logs import Run, aggregate_curves, load_eval_curve

#: Default output folder, found from this file so that the script runs from any working directory.
OUTPUT = Path(__file__).resolve().parent / "output" / "distractor_control"

SETTINGS = ("none", "ideal_gas", "video")
SETTING_LABELS = {"none": "no distractor", "ideal_gas": "ideal gas", "video": "natural video"}


def make_specs(args: argparse.Namespace) -> list[RunSpec]:
    specs = []
    for distractor in args.settings:
        env_kwargs = {
            "image_size": args.image_size,
            "action_repeat": args.action_repeat,
            "render_quality": "fast",
            "distractor": distractor,
        }
        for seed in args.seeds:
            for method in args.methods:
                specs.append(
                    RunSpec(
                        method=method,
                        domain=args.domain,
                        task=args.task,
                        seed=seed,
                        steps=args.steps,
                        folder=str(Path(args.output) / distractor / f"{method}_seed{seed}"),
                        env_kwargs=env_kwargs,
                        eval_freq=args.eval_freq,
                        eval_episodes=args.eval_episodes,
                        final_episodes=args.final_episodes,
                    )
                )
    return specs


def report(result: dict[str, Any]) -> str:
    spec = result["spec"]
    return (
        f"{spec['env_kwargs']['distractor']:>9} {spec['method']:>14} seed {spec['seed']}: "
        f"final return {result['final_return']:6.1f}"
    )


def plot(results: list[dict[str, Any]], args: argparse.Namespace, output: Path) -> Path:
    curves: dict[str, dict[str, Any]] = {}
    runs: dict[str, dict[str, list[Run]]] = {}
    for distractor in args.settings:
        panel = f"{args.domain}-{args.task}, {SETTING_LABELS[distractor]}"
        curves[panel], runs[panel] = {}, {}
        for method in args.methods:
            chosen = [
                result["spec"]
                for result in results
                if result["spec"]["method"] == method and result["spec"]["env_kwargs"]["distractor"] == distractor
            ]
            method_runs = [
                Run(METHOD_LABELS[method], panel, Path(spec["folder"]), spec["seed"], args.action_repeat) for spec in chosen
            ]
            method_curves = [load_eval_curve(run.path) for run in method_runs]
            curves[panel][METHOD_LABELS[method]] = aggregate_curves(method_curves, [args.action_repeat] * len(method_runs))
            runs[panel][METHOD_LABELS[method]] = method_runs
    return plot_learning_curves(
        curves,
        runs,
        output,
        title=f"{args.image_size}x{args.image_size} pixels, {args.eval_episodes} episodes per evaluation; "
        "mean ± 1 standard error over seeds",
    )


def summarize(results: list[dict[str, Any]], args: argparse.Namespace, wall_minutes: float) -> str:
    table: dict[str, dict[str, tuple[float, float]]] = {}
    for distractor in args.settings:
        table[distractor] = {}
        for method in args.methods:
            returns = [
                result["final_return"]
                for result in results
                if result["spec"]["method"] == method and result["spec"]["env_kwargs"]["distractor"] == distractor
            ]
            table[distractor][method] = mean_and_sem(returns)
    run_minutes = sum(result["seconds"] for result in results) / 60
    lines = [
        f"{args.domain}-{args.task} from {args.image_size}x{args.image_size} pixels, action repeat {args.action_repeat}, "
        f"{args.steps} agent steps ({args.steps * args.action_repeat} env steps) per run, seeds {args.seeds}; final "
        f"return = mean over {args.final_episodes} deterministic episodes of a fresh env, then mean ± standard error "
        f"over seeds. Sweep wall time {wall_minutes:.1f} min ({run_minutes:.1f} min of run time over "
        f"{len(results)} runs).",
        "",
        "| setting | " + " | ".join(METHOD_LABELS[method] for method in args.methods) + " |",
        "|---" * (len(args.methods) + 1) + "|",
    ]
    for distractor in args.settings:
        cells = [format_mean_sem(mean, sem) for mean, sem in table[distractor].values()]
        lines.append(f"| {SETTING_LABELS[distractor]} | " + " | ".join(cells) + " |")
    if "sac" in args.methods:
        lines += ["", "Ratio of mean final return to SAC (same encoder):"]
        for distractor in args.settings:
            sac = table[distractor]["sac"][0]
            ratios = ", ".join(
                f"{METHOD_LABELS[method]} {table[distractor][method][0] / sac:.2f}"
                if sac > 0
                else f"{METHOD_LABELS[method]} n/a"
                for method in args.methods
                if method != "sac"
            )
            lines.append(f"- {SETTING_LABELS[distractor]}: {ratios}")
    if "none" in args.settings:
        lines += ["", "Return under a distractor / the same method's return without one:"]
        for method in args.methods:
            clean = table["none"][method][0]
            kept = ", ".join(
                f"{SETTING_LABELS[distractor]} {table[distractor][method][0] / clean:.2f}" if clean > 0 else "n/a"
                for distractor in args.settings
                if distractor != "none"
            )
            lines.append(f"- {METHOD_LABELS[method]}: {kept}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    # DBCSAC with bisim discount 0.5: the invariance study's best bisimulation configuration (zoo_configs/dbcsac_c05.yml).
    add_common_arguments(parser, steps=4000, output=OUTPUT, methods=("dbcsac", "dbcsac_c05", "sac", "reconstruction"))
    parser.add_argument("--domain", default="cartpole")
    parser.add_argument("--task", default="swingup")
    parser.add_argument("--action-repeat", type=int, default=8)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--eval-freq", type=int, default=500, help="agent steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per learning-curve evaluation")
    parser.add_argument("--final-episodes", type=int, default=10, help="episodes of the final evaluation")
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps, args.eval_freq, args.eval_episodes, args.final_episodes = args.seeds[:2], 600, 300, 1, 1
        args.output = str(Path(args.output) / "quick")
    start = time.perf_counter()
    results = run_sweep(make_specs(args), args.workers, report)
    output = Path(args.output)
    text = summarize(results, args, (time.perf_counter() - start) / 60)
    print(text)
    print(f"learning curves: {plot(results, args, output / 'learning_curves.png')}")
    (output / "summary.md").write_text(text + "\n")
    (output / "summary.json").write_text(json.dumps({"args": vars(args), "results": results}, indent=2))


if __name__ == "__main__":
    main()
