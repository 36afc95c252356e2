"""The PlaNet benchmark at 100k environment steps: our agents next to the published pixel agents, then DBC's claim.

The field's common yardstick (PlaNet's tasks and action repeats, as in SAC-AE, CURL and DrQ): 84x84 RGB, 3 stacked
frames, 100k environment steps, evaluation of 10 episodes with the deterministic policy every 10k environment steps
and at the end, each evaluation on a fresh env with its own seed. Methods (:data:`sb3_dbc.experiments.methods.METHODS`),
at full scale (batch 128, hidden 1024 x 2, latent 50, 1000 seed steps, replay 100k, ``precision="bf16"``, whose
parity with float32 ``docs/precision.md`` shows):

- ``drq``: DrQ as published (``zoo_configs/drq.yml``: random shift, K = M = 2 augmented copies, tanh latent, the
  encoder in the critic's soft update 0.01, temperature lr 1e-3 and DrQ's temperature loss on alpha, orthogonal
  conv kernels, DrQ's update order);
- ``drq_delta_init``: the same with the SAC-AE / DBC authors' delta-orthogonal conv kernels and SB3's temperature
  loss on log(alpha) (how ``drq`` ran here until both were found);
- ``drq_paper``: ``drq`` as in DrQ's paper's runs, a GPU cell (four times ``drq``'s conv work per step): batch 512
  (the setting DrQ's repository names "to reproduce the paper") and DrQ's exact log-determinant of the tanh
  squashing (``policy_kwargs squash_log_det="exact"``); with ``--precision float32`` also DrQ's precision (a
  run's folder and label name its precision unless bf16);
- ``dbcsac``: DBCSAC as the authors ran it (``zoo_configs/dbcsac.yml``'s values, DBCSAC's defaults);
- ``dbcsac_authors``: the same on the authors' code path: their update order (``update_order="sequential"``: the
  actor and the bisimulation loss read the observations encoded again after the critic step; the default fused
  order reads the one pre-step conv pass), their temperature loss on alpha (``ent_coef_loss_on="ent_coef"``) and
  their 1000 updates at the first learning step (``initial_update_burst=999``);
- ``dbcsac_authors_tanh``: ``dbcsac_authors`` with the tanh on the latent that the paper's text describes and the
  authors' code leaves out (``use_tanh=True``): an unbounded latent, scaled by the bisimulation loss to reward
  units, swamps the one action input of the critic (``benchmarks/cartpole_behaviour.py --actor``);
- ``sac``: EncoderSAC without augmentation (the DBC paper's "SAC");
- ``dbcsac_c05_shift``: DBCSAC with ``bisim_discount=0.5`` and random shift (the invariance study's best).

Settings: ``none`` (the stock scene) or ``video`` (natural video in place of the sky: pans over the first half of
the photographs bundled with scikit-image, the invariance study's training set; the Distracting Control Suite's
DAVIS videos and the paper's Kinetics clips are not on our offline machines). Runs of ``none`` are also evaluated
zero-shot, unchanged, under natural video (the held-out half of the photographs) and under ideal gas (DMC-GB's
``video_easy`` question).

Each run checkpoints itself every 10k environment steps (:mod:`sb3_dbc.checkpoints`), so a killed sweep continues
each unfinished run from its newest checkpoint when rerun; a finished run writes ``result.json`` (the learning curve,
the loop's time by phase, the zero-shot returns) and is never rerun. ``--publish`` copies the per-run JSON to
``docs/results/planet100k/runs/`` (a fresh clone resumes the grid from them) with ``summary.json``, ``summary.md``
(per task: our mean ± SE next to the published rows, minutes per run, agent steps per second, the machine) and the
learning curves.

Run: ``python benchmarks/planet100k.py`` (cartpole-swingup, no distractor, DrQ and DBCSAC, 3 seeds, 2 runs at a time
with one torch thread each); ``--settings video --methods drq sac dbcsac dbcsac_c05_shift`` for the natural-video
step; ``--image-size 64`` for smaller images, ``--image-size 84 64`` for one grid and one summary over both sizes
(the summary holds only the grid's runs, so publish with every size that has runs); ``--summary-only`` to rebuild
the summary; ``--quick`` for a smoke run (32 px, a few hundred steps); ``--ray [ADDRESS]``
to run the cells as Ray tasks (a local Ray, or a cluster: ``docs/sweeps.md``). On a GPU machine (the runs train on
the GPU, SB3's ``device="auto"``; rendering stays on the CPU): ``--methods drq_paper --precision float32 --workers 3
--threads 4``.
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from sb3_dbc.common.stats import format_mean_sem, mean_and_sem, mean_and_sem_along, ratio_and_sem
from sb3_dbc.envs import distractors
from sb3_dbc.envs.dmc import PLANET_ACTION_REPEAT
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

OUTPUT = Path(__file__).resolve().parent / "output" / "planet100k"
PUBLISHED = Path(__file__).resolve().parents[1] / "docs" / "results" / "planet100k"

#: task -> (domain, task, the benchmark's action repeat).
TASKS = {
    f"{domain}-{task}": (domain, task, PLANET_ACTION_REPEAT[domain])
    for domain, task in (("cartpole", "swingup"), ("ball_in_cup", "catch"), ("reacher", "easy"), ("cheetah", "run"))
}
ENV_STEPS, EVAL_EVERY_ENV_STEPS, EVAL_EPISODES = 100_000, 10_000, 10
#: Published returns at 100k environment steps, mean and std over 10 seeds: DrQ (Kostrikov, Yarats & Fergus 2020,
#: arXiv 2004.13649, Table 1) and the baselines as in CURL's Table 1 (arXiv 2004.04136).
PUBLISHED_ROWS: dict[str, dict[str, tuple[float, float]]] = {
    "cartpole-swingup": {
        "DrQ": (759, 92),
        "CURL": (582, 146),
        "SAC-AE": (311, 11),
        "PlaNet": (297, 39),
        "SAC from states": (835, 22),
    },
    "ball_in_cup-catch": {
        "DrQ": (913, 53),
        "CURL": (769, 43),
        "SAC-AE": (391, 82),
        "PlaNet": (0, 0),
        "SAC from states": (746, 91),
    },
    "reacher-easy": {
        "DrQ": (601, 213),
        "CURL": (538, 233),
        "SAC-AE": (274, 14),
        "PlaNet": (20, 50),
        "SAC from states": (746, 25),
    },
    "cheetah-run": {
        "DrQ": (344, 67),
        "CURL": (299, 48),
        "SAC-AE": (267, 24),
        "PlaNet": (138, 88),
        "SAC from states": (616, 18),
    },
}
PUBLISHED_SOURCE = "DrQ (arXiv 2004.13649) Table 1, baselines as in CURL (arXiv 2004.04136) Table 1; mean ± std, 10 seeds"
#: DrQ's cartpole-swingup curve: the mean of the 10 seeds its repository ships (environment steps -> return).
DRQ_PUBLISHED_CURVE = {"cartpole-swingup": {16_000: 182, 32_000: 274, 48_000: 360, 64_000: 450, 80_000: 661, 96_000: 759}}
#: The lowest and highest of those 10 seeds at each point.
DRQ_PUBLISHED_RANGE = {
    "cartpole-swingup": {
        16_000: (97, 248),
        32_000: (240, 319),
        48_000: (279, 432),
        64_000: (352, 534),
        80_000: (421, 840),
        96_000: (572, 851),
    }
}
#: The aim for our DrQ: the published mean minus one published standard deviation.
DRQ_AIM = {task: rows["DrQ"][0] - rows["DrQ"][1] for task, rows in PUBLISHED_ROWS.items()}
#: Our methods that are DrQ as published (judged against the aim).
DRQ_METHODS = ("drq", "drq_delta_init", "drq_paper")

# The package's split of the default photographs, as lists (the run specs store them as JSON lists).
TRAIN_PHOTOS, HELD_OUT_PHOTOS = list(distractors.TRAIN_PHOTOS), list(distractors.HELD_OUT_PHOTOS)
SETTINGS: dict[str, dict[str, Any]] = {
    "none": {"distractor": "none"},
    "video": {"distractor": "video", "distractor_kwargs": {"photos": TRAIN_PHOTOS}},
}
SETTING_LABELS = {"none": "no distractor", "video": "natural video (photo pans, training half)"}
#: Models trained without distractors, evaluated unchanged under these (zero-shot).
ZERO_SHOT = {
    "natural video": {"distractor": "video", "distractor_kwargs": {"photos": HELD_OUT_PHOTOS}},
    "ideal gas": {"distractor": "ideal_gas"},
}
METHOD_CHOICES = (
    "drq",
    "drq_delta_init",
    "drq_paper",
    "dbcsac",
    "dbcsac_authors",
    "dbcsac_authors_tanh",
    "sac",
    "dbcsac_c05_shift",
)


def precision_of(spec: dict[str, Any]) -> str:
    return spec["model_kwargs"].get("precision", "bf16")


def run_name(spec: dict[str, Any]) -> str:
    """``<task>_<setting>_<method>_s<seed>_<px>px_<env steps>``, then ``_<precision>`` unless bf16 (the default), so
    that a float32 run never continues a bf16 run's checkpoints."""
    task = f"{spec['domain']}-{spec['task']}"
    setting = "video" if spec["env_kwargs"].get("distractor") == "video" else "none"
    size = spec["env_kwargs"]["image_size"]
    precision = "" if precision_of(spec) == "bf16" else f"_{precision_of(spec)}"
    steps = spec["env_kwargs"]["action_repeat"] * spec["steps"]
    return f"{task}_{setting}_{spec['method']}_s{spec['seed']}_{size}px_{steps}{precision}"


def method_label(method: str, precision: str) -> str:
    """The method's label, with its precision unless bf16."""
    return METHOD_LABELS[method] + ("" if precision == "bf16" else f", {precision}")


def make_specs(args: argparse.Namespace) -> list[RunSpec]:
    specs = []
    for task in args.tasks:
        domain, name, repeat = TASKS[task]
        steps = args.env_steps // repeat
        eval_freq = max(1, args.eval_every // repeat)
        for size, setting in itertools.product(args.image_sizes, args.settings):
            env_kwargs = {"image_size": size, "action_repeat": repeat, "frame_stack": 3, **SETTINGS[setting]}
            if args.quick:
                env_kwargs["render_quality"] = "fast"
            for method in args.methods:
                for seed in args.seeds:
                    model_kwargs = planet_model_kwargs(method, args.precision, args.quick)
                    spec = RunSpec(
                        method=method,
                        domain=domain,
                        task=name,
                        seed=seed,
                        steps=steps,
                        folder="",
                        env_kwargs=env_kwargs,
                        model_kwargs=model_kwargs,
                        eval_freq=eval_freq,
                        eval_episodes=args.eval_episodes,
                        final_episodes=args.eval_episodes,
                        zero_shot=ZERO_SHOT if setting == "none" else {},
                        checkpoint_freq=eval_freq,
                    )
                    folder = Path(args.output) / run_name(asdict(spec))
                    specs.append(RunSpec(**{**asdict(spec), "folder": str(folder)}))
    return specs


def task_of(result: dict[str, Any]) -> str:
    return f"{result['spec']['domain']}-{result['spec']['task']}"


def setting_of(result: dict[str, Any]) -> str:
    return "video" if result["spec"]["env_kwargs"].get("distractor") == "video" else "none"


def report(result: dict[str, Any]) -> str:
    """One run's line: task, setting, method, seed, image size (and precision unless bf16), return, minutes, curve."""
    spec = result["spec"]
    curve = " ".join(f"{point['env_steps'] / 1000:g}k:{point['mean_return']:.0f}" for point in result.get("curve", []))
    precision = precision_of(spec)
    variant = f"{spec['env_kwargs']['image_size']} px" + ("" if precision == "bf16" else f", {precision}")
    return (
        f"{task_of(result)} {setting_of(result)} {spec['method']} seed {spec['seed']} ({variant}): return "
        f"{result['final_return']:.1f} in {result['seconds'] / 60:.1f} min [{curve}]"
    )


def summary_rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run: the fields of ``summary.json``."""
    rows = []
    for result in results:
        spec = result["spec"]
        row = {
            "task": task_of(result),
            "method": spec["method"],
            "setting": setting_of(result),
            "seed": spec["seed"],
            "image_size": spec["env_kwargs"]["image_size"],
            "precision": precision_of(spec),
            "env_steps": result["env_steps"],
            "final_return": result["final_return"],
            "wall_s": result["seconds"],
            "agent_steps_per_s": spec["steps"] / result["seconds"],
        }
        for name, zero_shot in result.get("zero_shot", {}).items():
            row[f"zero_shot_{name.replace(' ', '_')}"] = zero_shot["final_return"]
        rows.append(row)
    return rows


def _group(rows: list[dict[str, Any]], **match: Any) -> list[dict[str, Any]]:
    return [row for row in rows if all(row[key] == value for key, value in match.items())]


def _variants(rows: list[dict[str, Any]]) -> list[tuple[str, int, str]]:
    """The (method, image size, precision) of summary rows, in the order of :data:`METHOD_CHOICES`, larger images
    first, bf16 first."""
    present = {(row["method"], row["image_size"], row["precision"]) for row in rows}
    return sorted(present, key=lambda v: (METHOD_CHOICES.index(v[0]), -v[1], v[2] != "bf16", v[2]))


def _variant(result: dict[str, Any]) -> dict[str, Any]:
    """A result's (method, image size, precision) as the keys of a summary row."""
    spec = result["spec"]
    return {"method": spec["method"], "image_size": spec["env_kwargs"]["image_size"], "precision": precision_of(spec)}


def kept_table(task_rows: list[dict[str, Any]]) -> list[str]:
    """The return kept when trained with natural video: the runs trained with it over the same method's runs at the
    same image size and precision trained without (mean ± SE by the delta method, :func:`ratio_and_sem`), for every
    variant that has both; ``[]`` when none has."""
    lines = []
    for method, size, precision in _variants(task_rows):
        variant = {"method": method, "image_size": size, "precision": precision}
        clean = [row["final_return"] for row in _group(task_rows, setting="none", **variant)]
        video = [row["final_return"] for row in _group(task_rows, setting="video", **variant)]
        if not clean or not video:
            continue
        kept, kept_sem = ratio_and_sem(video, clean)
        lines.append(
            f"| {method_label(method, precision)} | {size} | {len(clean)} / {len(video)} | "
            f"{format_mean_sem(*mean_and_sem(clean))} | {format_mean_sem(*mean_and_sem(video))} | "
            f"{format_mean_sem(kept, kept_sem, '.2f')} |"
        )
    if not lines:
        return []
    header = [
        f"Return kept when trained with {SETTING_LABELS['video']}: that return over the same method's return without "
        "distractor at the same image size (SE by the delta method):",
        "",
        "| method | px | seeds (none / video) | no distractor | natural video | kept |",
        "|---|---|---|---|---|---|",
    ]
    return [*header, *lines, ""]


def summarize(results: list[dict[str, Any]], args: argparse.Namespace) -> str:
    rows = summary_rows(results)
    lines = []
    for task in args.tasks:
        task_rows = _group(rows, task=task)
        if not task_rows:
            continue
        repeat = TASKS[task][2]
        lines += [
            f"## {task} (action repeat {repeat}), return at {args.env_steps // 1000}k environment steps",
            "",
            "| method | setting | px | seeds | return (mean ± SE) | min per run | agent steps / s |",
            "|---|---|---|---|---|---|---|",
        ]
        variants = _variants(task_rows)
        for setting in SETTINGS:
            for method, size, precision in variants:
                chosen = _group(task_rows, setting=setting, method=method, image_size=size, precision=precision)
                if not chosen:
                    continue
                mean, sem = mean_and_sem([row["final_return"] for row in chosen])
                minutes = np.mean([row["wall_s"] for row in chosen]) / 60
                speed = np.mean([row["agent_steps_per_s"] for row in chosen])
                lines.append(
                    f"| ours: {method_label(method, precision)} | {SETTING_LABELS[setting]} | {size} | {len(chosen)} | "
                    f"{format_mean_sem(mean, sem)} | {minutes:.0f} | {speed:.2f} |"
                )
        for name, (mean, std) in PUBLISHED_ROWS[task].items():
            lines.append(f"| published: {name} | no distractor | 84 | 10 | {mean} ± {std} (std) | | |")
        lines += ["", f"Published rows: {PUBLISHED_SOURCE}.", ""]
        for method, size, precision in variants:
            ours_drq = _group(task_rows, setting="none", method=method, image_size=size, precision=precision)
            if method not in DRQ_METHODS or size != 84 or not ours_drq:
                continue
            mean, sem = mean_and_sem([row["final_return"] for row in ours_drq])
            verdict = "meets" if mean >= DRQ_AIM[task] else "falls short of"
            lines += [
                f"Our {method_label(method, precision)} ({len(ours_drq)} seed{'s' * (len(ours_drq) != 1)}): "
                f"{format_mean_sem(mean, sem)}, which "
                f"{verdict} the aim of {DRQ_AIM[task]} (DrQ's published mean minus one published std).",
                "",
            ]
        zero_shot_keys = [f"zero_shot_{name.replace(' ', '_')}" for name in ZERO_SHOT]
        clean = [row for row in task_rows if row["setting"] == "none" and zero_shot_keys[0] in row]
        if clean:
            lines += [
                "Zero-shot (trained without distractors, evaluated unchanged; return kept = distractor / clean):",
                "",
                "| method | px | seeds | clean | " + " | ".join(ZERO_SHOT) + " | kept: " + " | kept: ".join(ZERO_SHOT) + " |",
                "|---|---|---|---|" + "---|" * (2 * len(ZERO_SHOT)),
            ]
            for method, size, precision in _variants(clean):
                chosen = _group(clean, method=method, image_size=size, precision=precision)
                base = [row["final_return"] for row in chosen]
                cells = [format_mean_sem(*mean_and_sem(base))]
                kept = []
                for key in zero_shot_keys:
                    values = [row[key] for row in chosen]
                    cells.append(format_mean_sem(*mean_and_sem(values)))
                    # No SE: the same models clean and zero-shot are paired, not the independent runs of ratio_and_sem.
                    kept.append(f"{np.mean(values) / np.mean(base):.2f}" if np.mean(base) > 0 else "n/a")
                label = method_label(method, precision)
                lines.append(f"| {label} | {size} | {len(chosen)} | " + " | ".join(cells + kept) + " |")
            lines.append("")
        lines += kept_table(task_rows)
        published_curve = DRQ_PUBLISHED_CURVE.get(task)
        curves = [result for result in results if task_of(result) == task and result.get("curve")]
        if published_curve and curves:
            lines += [
                "Learning curves against DrQ's published mean curve (return at environment steps):",
                "",
                "```",
                "published DrQ: " + " ".join(f"{steps // 1000}k:{value}" for steps, value in published_curve.items()),
                "published DrQ, lowest-highest of its 10 seeds: "
                + " ".join(f"{steps // 1000}k:{low}-{high}" for steps, (low, high) in DRQ_PUBLISHED_RANGE[task].items()),
                *[report(result) for result in curves],
                "```",
                "",
            ]
    return "\n".join(lines)


def plot(results: list[dict[str, Any]], args: argparse.Namespace, output: Path) -> Path | None:
    """Return over environment steps, mean ± 1 SE over seeds, one panel per (task, setting), one line per method and
    image size; DrQ's published mean curve where we have it."""
    from sb3_dbc.plotting import plot_learning_curves
    from sb3_dbc.zoo_logs import AggregateCurve, Run

    curves: dict[str, dict[str, AggregateCurve]] = {}
    runs: dict[str, dict[str, list[Run]]] = {}
    for task in args.tasks:
        repeat = TASKS[task][2]
        for setting in SETTINGS:
            panel = f"{task}, {SETTING_LABELS[setting]}"
            chosen = [
                result
                for result in results
                if task_of(result) == task and setting_of(result) == setting and result.get("curve")
            ]
            for method, size, precision in _variants([_variant(result) for result in chosen]):
                variant = {"method": method, "image_size": size, "precision": precision}
                sized = [result for result in chosen if _variant(result) == variant]
                length = min(len(result["curve"]) for result in sized)
                steps = np.array([point["env_steps"] for point in sized[0]["curve"][:length]])
                values = np.array([[point["mean_return"] for point in result["curve"][:length]] for result in sized])
                mean, sem = mean_and_sem_along(values, axis=0)
                label = f"{method_label(method, precision)}, {size} px"
                curves.setdefault(panel, {})[label] = AggregateCurve(steps, mean, sem, len(sized))
                runs.setdefault(panel, {})[label] = [
                    Run(label, panel, Path(result["spec"]["folder"]), result["spec"]["seed"], repeat) for result in sized
                ]
            if panel in curves and setting == "none" and task in DRQ_PUBLISHED_CURVE:
                published = DRQ_PUBLISHED_CURVE[task]
                label = "DrQ, published mean of 10 seeds"
                steps = np.array(list(published))
                curves[panel][label] = AggregateCurve(
                    steps, np.array(list(published.values()), float), np.full(len(steps), np.nan), 10
                )
                runs[panel][label] = [Run(label, panel, Path("."), None, repeat)]
    if not curves:
        return None
    return plot_learning_curves(
        curves,
        runs,
        output / "learning_curves.png",
        title="PlaNet benchmark, 100k environment steps: return, mean ± 1 SE over seeds",
        legend_outside=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["cartpole-swingup"], choices=list(TASKS))
    parser.add_argument("--settings", nargs="+", default=["none"], choices=list(SETTINGS))
    parser.add_argument("--methods", nargs="+", default=["drq", "dbcsac"], choices=list(METHOD_CHOICES))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--image-size",
        dest="image_sizes",
        type=int,
        nargs="+",
        default=[84],
        help="square image sizes in pixels (84); several give one grid and one summary over all of them",
    )
    parser.add_argument("--env-steps", type=int, default=ENV_STEPS, help=f"environment steps per run ({ENV_STEPS})")
    parser.add_argument("--eval-every", type=int, default=EVAL_EVERY_ENV_STEPS, help="environment steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES)
    parser.add_argument("--precision", default="bf16", choices=["float32", "bf16", "auto"])
    parser.add_argument("--quick", action="store_true", help="smoke run: one seed, 32 px, 1600 environment steps")
    add_sweep_arguments(parser, output=OUTPUT, published=PUBLISHED, threads=1)
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.image_sizes, args.env_steps, args.eval_every, args.eval_episodes = args.seeds[:1], [32], 1600, 800, 1
        args.output = str(Path(args.output) / "quick")
    output = Path(args.output)
    prepare_run_process()
    grid = BenchmarkGrid(make_specs(args), report, published_runs=PUBLISHED / "runs", name=run_name, restore=not args.quick)
    results, wall = collect_results(grid, args)
    header = sweep_header(results, len(grid.specs), args.workers, wall)
    precision = "precision bf16 where a label names none"
    text = f"{header} Torch threads per run: {args.threads}; {precision}.\n\n{summarize(results, args)}"
    print(text)
    data = {"machine": describe_machine(), "rows": summary_rows(results), "published": PUBLISHED_ROWS}
    files = write_summary(output, text, data)
    figure = plot(results, args, output) if results else None
    if figure is not None:
        print(f"figure: {figure}")
    if args.publish:
        publish(results, grid, PUBLISHED, [*files, *([figure] if figure else [])])


if __name__ == "__main__":
    main()
