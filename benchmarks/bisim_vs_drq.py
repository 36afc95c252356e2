"""Does bisimulation earn its place? DrQ + bisimulation against DrQ under real natural video (issue "Does
bisimulation earn its place?", results in ``docs/results/bisim_vs_drq/``).

The question: does a bisimulation loss on top of DrQ's whole recipe keep more of DrQ's return when the background is
real natural video? Cartpole-swingup, the PlaNet protocol (action repeat 8, 3 stacked frames, evaluation of 10
episodes with the deterministic policy every 10k environment steps on a fresh env), at the PlaNet grid's scale
(:data:`~sb3_dbc.experiments.methods.PLANET_MODEL_KWARGS`), float32. The natural video is real footage bundled offline
(:data:`~sb3_dbc.envs.video.BUNDLED_CLIPS`): training backgrounds :data:`~sb3_dbc.envs.video.TRAIN_CLIPS`, held-out
backgrounds :data:`~sb3_dbc.envs.video.HELD_OUT_CLIPS`, different whole clips, grey as in the paper.

Stages (``--stage``):

- ``selection``: the variants of DrQ + bisimulation (:data:`VARIANTS`, each a method of
  :data:`sb3_dbc.experiments.methods.METHODS` with the reason it addresses the loss's scale), trained with the training
  clips, 2 seeds (:data:`SELECTION_SEEDS`, not the grid's), 50k environment steps, 64 px. They are scored on the
  training clips only: no selection run is ever evaluated on the held-out clips. :func:`choose_variant` applies the
  rule (:data:`SELECTION_RULE`) once every selection run is in, and ``selection.json`` records the runs, the rule and
  the choice.
- ``grid``: DrQ and the chosen variant, the same seeds and backgrounds for both, 100k environment steps: (a) without
  distractors, evaluated zero-shot on the held-out clips and on ideal gas; (b) trained with the training clips,
  evaluated on them (the learning curve) and on the held-out clips.

Summary rows (``summary.json``): ``task``, ``method``, ``setting`` (``none``, ``video``, ``ideal_gas``), ``eval``
(``train_backgrounds``, ``held_out``, ``zero_shot_video``, ``zero_shot_ideal_gas``), ``seed``, ``env_steps``,
``image_size``, ``final_return``; ``summary.md`` holds the means ± SE, the difference between the methods with its SE,
and the mean learning curves. Runs checkpoint every 10k environment steps and resume when rerun; a finished run's
JSON is published to ``docs/results/bisim_vs_drq/runs/``.

Run: ``python benchmarks/bisim_vs_drq.py --stage selection`` (6 runs, 2 at a time); ``--summary-only --publish`` to
rebuild the summary from the stored runs; ``--quick`` for a smoke run (32 px, a few hundred steps).
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import asdict
from pathlib import Path
from typing import Any

from sb3_dbc.common.stats import format_mean_sem, mean_and_sem
from sb3_dbc.envs.dmc import PLANET_ACTION_REPEAT
from sb3_dbc.envs.video import HELD_OUT_CLIPS, TRAIN_CLIPS
from sb3_dbc.experiments.benchmark_cli import (
    BenchmarkGrid,
    add_sweep_arguments,
    collect_results,
    describe_machine,
    publish,
    sweep_header,
    write_summary,
)
from sb3_dbc.experiments.methods import METHOD_LABELS, planet_model_kwargs
from sb3_dbc.experiments.pixel_run import RunSpec, prepare_run_process

OUTPUT = Path(__file__).resolve().parent / "output" / "bisim_vs_drq"
PUBLISHED = Path(__file__).resolve().parents[1] / "docs" / "results" / "bisim_vs_drq"

DOMAIN, TASK = "cartpole", "swingup"
ACTION_REPEAT = PLANET_ACTION_REPEAT[DOMAIN]
EVAL_EVERY_ENV_STEPS, EVAL_EPISODES = 10_000, 10
#: The variants of DrQ + bisimulation the selection chooses from (their reasons: the comments of ``METHODS``).
VARIANTS = ("drq_bisim_c05", "drq_bisim_norm", "drq_bisim_simsr")
#: The selection's seeds: apart from the grid's 0-4, so that no final seed takes part in the choice.
SELECTION_SEEDS = (100, 101)
SELECTION_ENV_STEPS, SELECTION_IMAGE_SIZE = 50_000, 64
GRID_SEEDS, GRID_ENV_STEPS = (0, 1, 2, 3, 4), 100_000
SELECTION_RULE = (
    "the variant with the highest mean return on the training clips at 50k environment steps over the selection "
    "seeds (trained with the training clips, 64 px); ties go to the earlier variant of VARIANTS; held-out clips and "
    "the grid's seeds are never looked at"
)

#: The training settings: the stock scene, or the training clips in place of the sky.
TRAIN_VIDEO = {"distractor": "video", "video_source": "clips", "distractor_kwargs": {"clips": list(TRAIN_CLIPS)}}
HELD_OUT_VIDEO = {"distractor": "video", "video_source": "clips", "distractor_kwargs": {"clips": list(HELD_OUT_CLIPS)}}
SETTINGS: dict[str, dict[str, Any]] = {"none": {"distractor": "none"}, "video": TRAIN_VIDEO}
#: What each grid run is also evaluated on after training, unchanged (``zero_shot`` of its spec): name -> env kwargs.
GRID_ZERO_SHOT: dict[str, dict[str, dict[str, Any]]] = {
    "none": {"zero_shot_video": HELD_OUT_VIDEO, "zero_shot_ideal_gas": {"distractor": "ideal_gas"}},
    "video": {"held_out": HELD_OUT_VIDEO},
}
#: The ``eval`` of a run's learning curve and final return, by training setting.
CURVE_EVAL = {"none": "train_backgrounds", "video": "train_backgrounds"}


def run_name(spec: dict[str, Any]) -> str:
    """``<task>_<setting>_<method>_s<seed>_<px>px_<env steps>``."""
    setting = "video" if spec["env_kwargs"].get("distractor") == "video" else "none"
    steps = spec["env_kwargs"]["action_repeat"] * spec["steps"]
    size = spec["env_kwargs"]["image_size"]
    return f"{spec['domain']}-{spec['task']}_{setting}_{spec['method']}_s{spec['seed']}_{size}px_{steps}"


def make_specs(args: argparse.Namespace) -> list[RunSpec]:
    """The runs of ``args.stage``: every (setting, method, seed) at each image size."""
    if args.stage == "selection":
        methods, settings = list(VARIANTS), ["video"]
    else:
        if args.chosen is None:
            raise SystemExit(
                "--stage grid needs --chosen VARIANT (the selection's choice, docs/results/bisim_vs_drq/selection.json)"
            )
        methods, settings = ["drq", args.chosen], args.settings
    steps = args.env_steps // ACTION_REPEAT
    eval_freq = max(1, args.eval_every // ACTION_REPEAT)
    specs = []
    # Seed by seed, every method within a seed: a grid cut short holds comparable runs of every method.
    for size, setting, seed, method in itertools.product(args.image_sizes, settings, args.seeds, methods):
        env_kwargs = {"image_size": size, "action_repeat": ACTION_REPEAT, "frame_stack": 3, **SETTINGS[setting]}
        if args.quick:
            env_kwargs["render_quality"] = "fast"
        spec = RunSpec(
            method=method,
            domain=DOMAIN,
            task=TASK,
            seed=seed,
            steps=steps,
            folder="",
            env_kwargs=env_kwargs,
            model_kwargs=planet_model_kwargs(method, args.precision, args.quick),
            eval_freq=eval_freq,
            eval_episodes=args.eval_episodes,
            final_episodes=args.eval_episodes,
            zero_shot=GRID_ZERO_SHOT[setting] if args.stage == "grid" else {},
            checkpoint_freq=eval_freq,
        )
        specs.append(RunSpec(**{**asdict(spec), "folder": str(Path(args.output) / run_name(asdict(spec)))}))
    return specs


def setting_of(result: dict[str, Any]) -> str:
    return "video" if result["spec"]["env_kwargs"].get("distractor") == "video" else "none"


def report(result: dict[str, Any]) -> str:
    """One run's line: setting, method, seed, image size, return, minutes, curve, zero-shot returns."""
    spec = result["spec"]
    curve = " ".join(f"{point['env_steps'] / 1000:g}k:{point['mean_return']:.0f}" for point in result.get("curve", []))
    zero_shot = "".join(f" {name} {value['final_return']:.1f}" for name, value in result.get("zero_shot", {}).items())
    return (
        f"{spec['domain']}-{spec['task']} {setting_of(result)} {spec['method']} seed {spec['seed']} "
        f"({spec['env_kwargs']['image_size']} px): return {result['final_return']:.1f} in {result['seconds'] / 60:.1f} min "
        f"[{curve}]{zero_shot}"
    )


def summary_rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``summary.json``: one per run and evaluation (its training backgrounds, then each zero-shot one)."""
    rows = []
    for result in results:
        spec = result["spec"]
        setting = setting_of(result)
        common = {
            "task": f"{spec['domain']}-{spec['task']}",
            "method": spec["method"],
            "seed": spec["seed"],
            "env_steps": result["env_steps"],
            "image_size": spec["env_kwargs"]["image_size"],
        }
        rows.append({**common, "setting": setting, "eval": CURVE_EVAL[setting], "final_return": result["final_return"]})
        for name, value in result.get("zero_shot", {}).items():
            # The rows of a zero-shot evaluation keep the setting the run trained in, as the keys ask.
            rows.append({**common, "setting": setting, "eval": name, "final_return": value["final_return"]})
    return rows


def choose_variant(rows: list[dict[str, Any]], expected_seeds: tuple[int, ...] = SELECTION_SEEDS) -> dict[str, Any]:
    """Apply :data:`SELECTION_RULE` to the selection's summary rows.

    :param rows: :func:`summary_rows` of the selection runs (rows of other evaluations are refused).
    :param expected_seeds: the seeds every variant must have.
    :return: ``{"chosen": method or None, "means": {method: mean}, "missing": [(method, seed), ...]}``; ``chosen`` is
        None until every variant has every seed.
    :raises ValueError: a row evaluated on anything but the training backgrounds.
    """
    looked = sorted({row["eval"] for row in rows} - {"train_backgrounds"})
    if looked:
        raise ValueError(f"the selection may look at the training backgrounds only, got rows of {looked}")
    returns = {method: {row["seed"]: row["final_return"] for row in rows if row["method"] == method} for method in VARIANTS}
    missing = [(method, seed) for method in VARIANTS for seed in expected_seeds if seed not in returns[method]]
    means = {
        method: sum(by_seed[seed] for seed in expected_seeds) / len(expected_seeds)
        for method, by_seed in returns.items()
        if all(seed in by_seed for seed in expected_seeds)
    }
    chosen = None if missing else max(VARIANTS, key=lambda method: (means[method], -VARIANTS.index(method)))
    return {"chosen": chosen, "means": means, "missing": [list(item) for item in missing]}


def _mean_curve(results: list[dict[str, Any]]) -> str:
    length = min(len(result["curve"]) for result in results)
    points = []
    for k in range(length):
        mean, sem = mean_and_sem([result["curve"][k]["mean_return"] for result in results])
        points.append(f"{results[0]['curve'][k]['env_steps'] / 1000:g}k {format_mean_sem(mean, sem, '.0f')}")
    return ", ".join(points)


def summarize(results: list[dict[str, Any]], rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    lines = ["| method | setting | eval | px | seeds | return (mean ± SE) |", "|---|---|---|---|---|---|"]
    keys = sorted({(row["method"], row["setting"], row["eval"], row["image_size"]) for row in rows})
    for method, setting, evaluation, size in keys:
        key = (method, setting, evaluation, size)
        chosen = [r["final_return"] for r in rows if (r["method"], r["setting"], r["eval"], r["image_size"]) == key]
        lines.append(
            f"| {METHOD_LABELS[method]} | {setting} | {evaluation} | {size} | {len(chosen)} | "
            f"{format_mean_sem(*mean_and_sem(chosen))} |"
        )
    lines += ["", "Mean learning curves (return on the training backgrounds, mean ± SE over seeds):", ""]
    for method in sorted({result["spec"]["method"] for result in results}):
        for setting in SETTINGS:
            chosen = [r for r in results if r["spec"]["method"] == method and setting_of(r) == setting and r.get("curve")]
            if chosen:
                lines.append(f"- {METHOD_LABELS[method]}, {setting}: {_mean_curve(chosen)}")
    if args.stage == "selection":
        selection = choose_variant(rows)
        lines += ["", f"Selection rule: {SELECTION_RULE}."]
        if selection["chosen"] is None:
            lines.append(f"Not chosen yet: {len(selection['missing'])} selection runs missing ({selection['missing']}).")
        else:
            lines.append(f"Chosen: {selection['chosen']} ({METHOD_LABELS[selection['chosen']]}).")
    else:
        lines += ["", *difference_lines(rows, args.chosen)]
    return "\n".join(lines)


def difference_lines(rows: list[dict[str, Any]], chosen: str) -> list[str]:
    """The chosen variant minus DrQ per (setting, eval, px), with the SE of a difference of independent means."""
    lines = ["| setting | eval | px | DrQ + bisimulation - DrQ (± SE) | ratio of means |", "|---|---|---|---|---|"]
    keys = sorted({(row["setting"], row["eval"], row["image_size"]) for row in rows})
    for setting, evaluation, size in keys:
        groups = {}
        for method in ("drq", chosen):
            key = (method, setting, evaluation, size)
            groups[method] = [
                r["final_return"] for r in rows if (r["method"], r["setting"], r["eval"], r["image_size"]) == key
            ]
        if not all(groups.values()):
            continue
        (mean_drq, sem_drq), (mean_bisim, sem_bisim) = mean_and_sem(groups["drq"]), mean_and_sem(groups[chosen])
        difference_sem = (sem_drq**2 + sem_bisim**2) ** 0.5
        ratio = mean_bisim / mean_drq if mean_drq else float("nan")
        lines.append(
            f"| {setting} | {evaluation} | {size} | {format_mean_sem(mean_bisim - mean_drq, difference_sem)} | {ratio:.2f} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stage", choices=["selection", "grid"], default="selection")
    parser.add_argument("--chosen", choices=list(VARIANTS), default=None, help="with --stage grid: the selection's choice")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS), help="grid settings")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="default: the stage's seeds")
    parser.add_argument("--image-size", dest="image_sizes", type=int, nargs="+", default=None, help="default: 64 / 84")
    parser.add_argument("--env-steps", type=int, default=None, help="default: 50k for the selection, 100k for the grid")
    parser.add_argument("--eval-every", type=int, default=EVAL_EVERY_ENV_STEPS)
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES)
    # float32 by default: every CPU and GPU has it, so a grid's runs match whichever machine trains them (bf16 needs
    # AVX512-BF16 or AMX on a CPU; a run's precision is part of its spec, so a mismatch is refused on resume).
    parser.add_argument("--precision", default="float32", choices=["float32", "bf16"])
    parser.add_argument("--quick", action="store_true", help="smoke run: one seed, 32 px, 1600 environment steps")
    add_sweep_arguments(parser, output=OUTPUT, published=PUBLISHED, threads=1)
    args = parser.parse_args()
    selection = args.stage == "selection"
    args.seeds = args.seeds or list(SELECTION_SEEDS if selection else GRID_SEEDS)
    args.image_sizes = args.image_sizes or [SELECTION_IMAGE_SIZE if selection else 84]
    args.env_steps = args.env_steps or (SELECTION_ENV_STEPS if selection else GRID_ENV_STEPS)
    if args.quick:
        args.seeds, args.image_sizes, args.env_steps, args.eval_every, args.eval_episodes = args.seeds[:1], [32], 1600, 800, 1
        args.output = str(Path(args.output) / "quick")
    output = Path(args.output)
    prepare_run_process()
    grid = BenchmarkGrid(make_specs(args), report, published_runs=PUBLISHED / "runs", name=run_name, restore=not args.quick)
    results, wall = collect_results(grid, args)
    rows = summary_rows(results)
    header = sweep_header(results, len(grid.specs), args.workers, wall)
    text = f"{header} Torch threads per run: {args.threads}; precision {args.precision}.\n\n{summarize(results, rows, args)}"
    print(text)
    stem = "selection" if selection else "summary"
    data: dict[str, Any] = {"machine": describe_machine(), "rows": rows}
    if selection:
        data.update(rule=SELECTION_RULE, variants=list(VARIANTS), seeds=args.seeds, **choose_variant(rows, tuple(args.seeds)))
    # The grid's summary.json is the list of rows itself; the selection's adds the rule and the choice.
    files = write_summary(output, text, data if selection else rows, stem=stem)
    if args.publish:
        publish(results, grid, PUBLISHED, files)


if __name__ == "__main__":
    main()
