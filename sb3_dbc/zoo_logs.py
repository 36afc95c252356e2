"""Learning curves and final-return tables from rl_zoo3 log folders (pure functions; matplotlib's Agg canvas).

rl_zoo3's layout, which ``sb3-dbc train`` keeps::

    <log_folder>/<algo>/<env name>_<run id>/        env name: the env id with "/" replaced by "-"
        evaluations.npz                             EvalCallback: timesteps, results (n_evals, n_episodes)
        0.monitor.csv                               training episodes (r, l, t)
        <env name>/config.yml, args.yml             hyperparameters (env_kwargs) and command-line arguments

SB3 counts *agent* steps (``model.num_timesteps``); with an action repeat of k each agent step is k environment
steps. Curves are plotted against environment steps, the unit of the DBC paper and most pixel-control papers.
"""

from __future__ import annotations

import csv
import inspect
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

CURVE_SOURCES = ("eval", "train")


@dataclass(frozen=True)
class Run:
    """
    One training run found in a log folder.

    :param algo: algorithm folder name (e.g. ``"dbcsac"``).
    :param env_id: Gymnasium id the run trained on.
    :param path: the run folder ``<log_folder>/<algo>/<env name>_<run id>``.
    :param seed: the run's ``--seed`` (from ``args.yml``; ``None`` if unknown).
    :param action_repeat: environment steps per agent step.
    """

    algo: str
    env_id: str
    path: Path
    seed: int | None
    action_repeat: int


@dataclass(frozen=True)
class Curve:
    """
    :param agent_steps: x values in agent steps (SB3 timesteps), increasing.
    :param returns: y values: mean evaluation return, or training episode return.
    """

    agent_steps: np.ndarray
    returns: np.ndarray


@dataclass(frozen=True)
class AggregateCurve:
    """
    Mean and standard error over runs, on a common x grid.

    :param env_steps: x values in environment steps.
    :param mean: mean over runs.
    :param sem: standard error of the mean (sample std / sqrt(n); zero for a single run).
    :param n_runs: number of runs averaged.
    """

    env_steps: np.ndarray
    mean: np.ndarray
    sem: np.ndarray
    n_runs: int


def env_folder_name(env_id: str) -> str:
    """:return: rl_zoo3's folder name for ``env_id`` (``"/"`` becomes ``"-"``; ``"module:Id"`` keeps ``Id``)."""
    name = env_id.replace("/", "-")
    if ":" in name:
        name = name.split(":", 1)[1]
    return name


class _RunFileLoader(yaml.SafeLoader):
    """SafeLoader that reads rl_zoo3's ``config.yml`` / ``args.yml`` (OrderedDict and tuple tags) without executing code."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    # rl_zoo3 dumps OrderedDict([(key, value), ...]) as !!python/object/apply with a list of [key, value] pairs.
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {key: value for key, value in pairs}


def _other_python_object(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> str:
    # Anything else (a class, a schedule object): keep its tag as text rather than importing code.
    return f"<python/{suffix}>"


_RunFileLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)
_RunFileLoader.add_constructor("tag:yaml.org,2002:python/tuple", lambda loader, node: tuple(loader.construct_sequence(node)))
_RunFileLoader.add_multi_constructor("tag:yaml.org,2002:python/", _other_python_object)


def read_run_file(path: str | Path) -> dict[str, Any]:
    """
    :param path: a ``config.yml`` or ``args.yml`` written by rl_zoo3.
    :return: its content as a plain dict (an empty dict if the file does not exist).
    """
    path = Path(path)
    if not path.is_file():
        return {}
    with open(path) as file:
        content = yaml.load(file, Loader=_RunFileLoader)  # a SafeLoader subclass: no code runs
    if not isinstance(content, dict):
        raise ValueError(f"{path} does not hold a mapping")
    return content


def default_action_repeat(env_id: str) -> int | None:
    """
    The action repeat an env id uses when ``env_kwargs`` do not set one.

    :param env_id: a registered Gymnasium id.
    :return: the spec's ``action_repeat`` kwarg, else the entry point's default for that parameter, else 1 when
        the entry point has no such parameter (one agent step is one environment step); ``None`` when the id is
        not registered in this process.
    """
    import gymnasium as gym

    if env_id not in gym.registry:
        return None
    spec = gym.spec(env_id)
    if "action_repeat" in spec.kwargs:
        return int(spec.kwargs["action_repeat"])
    entry_point = spec.entry_point
    if isinstance(entry_point, str):
        from gymnasium.envs.registration import load_env_creator

        entry_point = load_env_creator(entry_point)
    try:
        parameter = inspect.signature(entry_point).parameters.get("action_repeat")
    except (TypeError, ValueError):
        return None
    if parameter is None:
        return 1
    return None if parameter.default is inspect.Parameter.empty else int(parameter.default)


def find_runs(log_folder: str | Path, algo: str, env_id: str, action_repeat: int | None = None) -> list[Run]:
    """
    List the runs of ``algo`` on ``env_id`` under an rl_zoo3 log folder.

    :param log_folder: the folder given to ``train -f``.
    :param algo: algorithm name (its sub-folder).
    :param env_id: Gymnasium id.
    :param action_repeat: override for every run; by default read from each run's saved ``env_kwargs``, falling
        back to :func:`default_action_repeat`.
    :return: runs sorted by run id (possibly empty).
    """
    algo_folder = Path(log_folder) / algo
    name = env_folder_name(env_id)
    pattern = re.compile(rf"^{re.escape(name)}_(\d+)(_[0-9a-fA-F-]+)?$")
    found = []
    if algo_folder.is_dir():
        for path in algo_folder.iterdir():
            match = pattern.match(path.name)
            if path.is_dir() and match:
                found.append((int(match.group(1)), path))
    runs = []
    for _, path in sorted(found, key=lambda item: (item[0], item[1].name)):
        config = read_run_file(path / name / "config.yml")
        args = read_run_file(path / name / "args.yml")
        repeat = action_repeat
        if repeat is None:
            env_kwargs = config.get("env_kwargs") or args.get("env_kwargs") or {}
            repeat = env_kwargs.get("action_repeat") if isinstance(env_kwargs, dict) else None
        if repeat is None:
            repeat = default_action_repeat(env_id)
        if repeat is None:
            raise ValueError(
                f"Cannot tell the action repeat of run {path}: its config.yml sets none and {env_id!r} is not "
                "registered here; pass action_repeat (--action-repeat on the command line)"
            )
        seed = args.get("seed")
        runs.append(Run(algo, env_id, path, int(seed) if seed is not None else None, int(repeat)))
    return runs


def load_eval_curve(run_path: str | Path) -> Curve:
    """
    :param run_path: a run folder holding ``evaluations.npz`` (written when training with ``--eval-freq`` > 0).
    :return: mean evaluation return per evaluation, against agent steps.
    """
    path = Path(run_path) / "evaluations.npz"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} does not exist: the run was trained without evaluation (--eval-freq <= 0); "
            "plot its training episodes instead (source='train', --source train)"
        )
    with np.load(path) as data:
        timesteps = np.asarray(data["timesteps"], dtype=np.float64)
        results = np.asarray(data["results"], dtype=np.float64)
    if len(timesteps) == 0:
        raise ValueError(f"{path} holds no evaluation yet")
    return Curve(timesteps, results.reshape(len(timesteps), -1).mean(axis=1))


def load_train_curve(run_path: str | Path) -> Curve:
    """
    :param run_path: a run folder holding SB3 ``*.monitor.csv`` files (one per training env).
    :return: training episode returns against the agent step at which each episode ended (all envs pooled,
        ordered by wall time, the way SB3's ``results_plotter`` does it).
    """
    files = sorted(Path(run_path).glob("*.monitor.csv"))
    if not files:
        raise FileNotFoundError(f"No *.monitor.csv file in {run_path}")
    episodes = []
    for file_path in files:
        with open(file_path, newline="") as file:
            first = file.readline()
            if not first.startswith("#"):
                raise ValueError(f"{file_path} is not an SB3 monitor file (no '#' header line)")
            for row in csv.DictReader(file):
                episodes.append((float(row["t"]), float(row["l"]), float(row["r"])))
    if not episodes:
        raise ValueError(f"No finished training episode in {run_path}")
    episodes.sort()
    lengths = np.array([episode[1] for episode in episodes])
    returns = np.array([episode[2] for episode in episodes])
    return Curve(np.cumsum(lengths), returns)


def load_curve(run: Run, source: str = "eval") -> Curve:
    """
    :param run: a run from :func:`find_runs`.
    :param source: ``"eval"`` (``evaluations.npz``) or ``"train"`` (monitor files).
    :return: the run's curve.
    """
    if source not in CURVE_SOURCES:
        raise ValueError(f"Unknown curve source {source!r}; accepted: {list(CURVE_SOURCES)}")
    return load_eval_curve(run.path) if source == "eval" else load_train_curve(run.path)


def aggregate_curves(curves: Sequence[Curve], action_repeats: Sequence[int]) -> AggregateCurve:
    """
    Average curves over runs, in environment steps.

    Each curve's x is converted to environment steps (agent steps x its action repeat); the curves are then
    interpolated linearly onto the union of their x values inside the range that all of them cover, so runs
    evaluated at the same steps are averaged exactly and nothing is extrapolated.

    :param curves: one curve per run.
    :param action_repeats: each run's action repeat, same order.
    :return: mean and standard error over runs.
    """
    if len(curves) == 0:
        raise ValueError("aggregate_curves needs at least one curve")
    if len(curves) != len(action_repeats):
        raise ValueError(f"Got {len(curves)} curves but {len(action_repeats)} action repeats")
    xs = [curve.agent_steps * repeat for curve, repeat in zip(curves, action_repeats, strict=True)]
    start = max(float(x[0]) for x in xs)
    stop = min(float(x[-1]) for x in xs)
    if start > stop:
        raise ValueError(f"The runs share no step range (latest start {start:g} > earliest end {stop:g} env steps)")
    grid = np.unique(np.concatenate([x[(x >= start) & (x <= stop)] for x in xs]))
    values = np.stack([np.interp(grid, x, curve.returns) for x, curve in zip(xs, curves, strict=True)])
    n_runs = len(curves)
    sem = values.std(axis=0, ddof=1) / math.sqrt(n_runs) if n_runs > 1 else np.zeros_like(grid)
    return AggregateCurve(grid, values.mean(axis=0), sem, n_runs)


def _repeat_label(runs_by_algo: dict[str, list[Run]]) -> str:
    repeats = {algo: sorted({run.action_repeat for run in runs}) for algo, runs in runs_by_algo.items() if runs}
    distinct = sorted({repeat for values in repeats.values() for repeat in values})
    if len(distinct) == 1:
        return f"action repeat {distinct[0]}"
    return "action repeat " + ", ".join(f"{algo}: {'/'.join(map(str, values))}" for algo, values in repeats.items())


def plot_learning_curves(
    curves: dict[str, dict[str, AggregateCurve]],
    runs: dict[str, dict[str, list[Run]]],
    output: str | Path,
    source: str = "eval",
    title: str | None = None,
) -> Path:
    """
    Draw one panel per env, one line per algorithm (mean, shaded +-1 standard error) and save a PNG.

    :param curves: ``{env_id: {algo: aggregate}}``.
    :param runs: ``{env_id: {algo: runs}}`` (for the action repeat in each title).
    :param output: PNG path (parent folders are created).
    :param source: ``"eval"`` or ``"train"``, for the y label.
    :param title: optional figure title.
    :return: the PNG path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not curves:
        raise ValueError("Nothing to plot: no curve given")
    n_panels = len(curves)
    n_cols = min(n_panels, 3)
    n_rows = math.ceil(n_panels / n_cols)
    figure = Figure(figsize=(5.0 * n_cols, 3.8 * n_rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(n_rows, n_cols, squeeze=False).ravel()
    y_label = "evaluation return (mean over episodes)" if source == "eval" else "training episode return"
    for ax, (env_id, by_algo) in zip(axes, curves.items(), strict=False):
        for algo, aggregate in by_algo.items():
            seeds = "run" if aggregate.n_runs == 1 else "runs"
            (line,) = ax.plot(aggregate.env_steps, aggregate.mean, label=f"{algo} ({aggregate.n_runs} {seeds})")
            ax.fill_between(
                aggregate.env_steps,
                aggregate.mean - aggregate.sem,
                aggregate.mean + aggregate.sem,
                color=line.get_color(),
                alpha=0.25,
                linewidth=0,
            )
        ax.set_title(f"{env_id}\n{_repeat_label(runs.get(env_id, {}))}", fontsize=10)
        ax.set_xlabel("environment steps (agent steps x action repeat)")
        ax.set_ylabel(y_label)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    figure.suptitle(title or "mean ± 1 standard error over runs (seeds)", fontsize=11)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=110)
    return output


FINAL_RETURN_COLUMNS = (
    "row",
    "algo",
    "env",
    "run",
    "seed",
    "action_repeat",
    "agent_steps",
    "env_steps",
    "final_return",
    "sem",
    "n_runs",
)


def final_return_rows(
    run_curves: dict[str, dict[str, list[tuple[Run, Curve]]]], curves: dict[str, dict[str, AggregateCurve]]
) -> list[dict[str, Any]]:
    """
    Table of final returns: one ``"run"`` row per run (its last point) and one ``"mean"`` row per (env, algo)
    (the last point of the aggregate curve: the largest step every run reached).

    :param run_curves: ``{env_id: {algo: [(run, curve), ...]}}``.
    :param curves: ``{env_id: {algo: aggregate}}``.
    :return: rows keyed by :data:`FINAL_RETURN_COLUMNS`.
    """
    rows: list[dict[str, Any]] = []
    for env_id, by_algo in run_curves.items():
        for algo, pairs in by_algo.items():
            for run, curve in pairs:
                rows.append(
                    {
                        "row": "run",
                        "algo": algo,
                        "env": env_id,
                        "run": run.path.name,
                        "seed": "" if run.seed is None else run.seed,
                        "action_repeat": run.action_repeat,
                        "agent_steps": int(curve.agent_steps[-1]),
                        "env_steps": int(curve.agent_steps[-1] * run.action_repeat),
                        "final_return": float(curve.returns[-1]),
                        "sem": "",
                        "n_runs": 1,
                    }
                )
            aggregate = curves[env_id][algo]
            repeats = sorted({run.action_repeat for run, _ in pairs})
            rows.append(
                {
                    "row": "mean",
                    "algo": algo,
                    "env": env_id,
                    "run": "",
                    "seed": "",
                    "action_repeat": repeats[0] if len(repeats) == 1 else "/".join(map(str, repeats)),
                    "agent_steps": int(aggregate.env_steps[-1] / repeats[0]) if len(repeats) == 1 else "",
                    "env_steps": int(aggregate.env_steps[-1]),
                    "final_return": float(aggregate.mean[-1]),
                    "sem": float(aggregate.sem[-1]),
                    "n_runs": aggregate.n_runs,
                }
            )
    return rows


def write_final_returns_csv(rows: list[dict[str, Any]], output: str | Path) -> Path:
    """
    :param rows: from :func:`final_return_rows`.
    :param output: CSV path (parent folders are created).
    :return: the CSV path.
    """
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    with open(output, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(FINAL_RETURN_COLUMNS))
        writer.writeheader()
        writer.writerows(rows)
    return output


def summarize_runs(
    log_folder: str | Path,
    algos: Sequence[str],
    env_ids: Sequence[str],
    output: str | Path,
    csv_output: str | Path | None = None,
    source: str = "eval",
    action_repeat: int | None = None,
    title: str | None = None,
) -> tuple[Path, Path, list[dict[str, Any]]]:
    """
    Find runs, plot mean +- standard error learning curves and write the final-return table.

    :param log_folder: rl_zoo3 log folder.
    :param algos: algorithms to include (a missing one on some env is skipped for that env only).
    :param env_ids: env ids, one panel each.
    :param output: learning-curve PNG.
    :param csv_output: final-return CSV (default: ``output`` with a ``.csv`` suffix).
    :param source: ``"eval"`` or ``"train"``.
    :param action_repeat: override for every run (default: from each run's config).
    :param title: optional figure title.
    :return: PNG path, CSV path and the table rows.
    """
    if source not in CURVE_SOURCES:
        raise ValueError(f"Unknown curve source {source!r}; accepted: {list(CURVE_SOURCES)}")
    runs: dict[str, dict[str, list[Run]]] = {}
    run_curves: dict[str, dict[str, list[tuple[Run, Curve]]]] = {}
    curves: dict[str, dict[str, AggregateCurve]] = {}
    for env_id in env_ids:
        for algo in algos:
            found = find_runs(log_folder, algo, env_id, action_repeat)
            if not found:
                continue
            pairs = [(run, load_curve(run, source)) for run in found]
            runs.setdefault(env_id, {})[algo] = found
            run_curves.setdefault(env_id, {})[algo] = pairs
            curves.setdefault(env_id, {})[algo] = aggregate_curves(
                [curve for _, curve in pairs], [run.action_repeat for run, _ in pairs]
            )
    if not curves:
        raise FileNotFoundError(
            f"No run of {list(algos)} on {list(env_ids)} under {log_folder} "
            f"(expected folders like {Path(log_folder) / algos[0] / (env_folder_name(env_ids[0]) + '_1')})"
        )
    png = plot_learning_curves(curves, runs, output, source=source, title=title)
    rows = final_return_rows(run_curves, curves)
    csv_path = write_final_returns_csv(rows, csv_output if csv_output is not None else Path(output).with_suffix(".csv"))
    return png, csv_path, rows


def save_observation_rows(
    rows: Sequence[tuple[str, Sequence[np.ndarray]]],
    output: str | Path,
    frame_labels: Sequence[str] | None = None,
    title: str | None = None,
    frame_channels: int = 3,
) -> Path:
    """
    Save rows of observations (the newest frame of each stack) as one labelled PNG.

    :param rows: ``(row label, observations)`` pairs; each observation is a channel-first stack
        ``(k * frame_channels, H, W)`` uint8, as :func:`sb3_dbc.make_dmc_env` returns.
    :param output: PNG path (parent folders are created).
    :param frame_labels: optional caption per column (e.g. the step of each observation).
    :param title: optional figure title.
    :param frame_channels: channels per frame (3 for RGB, 1 for grey).
    :return: the PNG path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from sb3_dbc.envs.visualize import frame_strip

    if not rows or any(len(observations) == 0 for _, observations in rows):
        raise ValueError("save_observation_rows needs at least one row with at least one observation")
    n_cols = max(len(observations) for _, observations in rows)
    figure = Figure(figsize=(1.5 * n_cols, 1.7 * len(rows) + 0.5), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(rows), n_cols, squeeze=False)
    for row_index, (label, observations) in enumerate(rows):
        for col in range(n_cols):
            ax = axes[row_index, col]
            ax.set_xticks([])
            ax.set_yticks([])
            if col >= len(observations):
                ax.set_visible(False)
                continue
            # One observation -> its newest frame as (H, W, 3) RGB.
            ax.imshow(frame_strip([observations[col]], frame_channels=frame_channels), interpolation="nearest")
            if col == 0:
                ax.set_ylabel(label, fontsize=8)
            if frame_labels is not None and row_index == 0 and col < len(frame_labels):
                ax.set_title(frame_labels[col], fontsize=8)
    if title:
        figure.suptitle(title, fontsize=9)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=110)
    return output
