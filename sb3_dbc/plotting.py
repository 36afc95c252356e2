"""Learning-curve figures, final-return CSV files and observation strips (matplotlib's Agg canvas, no pyplot).

The runs and curves come from :mod:`sb3_dbc.zoo_logs` (rl_zoo3 log folders); this module draws and writes them.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_dbc.common.stats import NOT_AVAILABLE
from sb3_dbc.zoo_logs import (
    FINAL_RETURN_COLUMNS,
    AggregateCurve,
    Run,
    collect_runs,
    final_return_rows,
)

__all__ = ["plot_learning_curves", "save_observation_rows", "summarize_runs", "write_final_returns_csv"]


def _repeat_label(runs_by_algo: dict[str, list[Run]]) -> str:
    repeats = {algo: sorted({run.action_repeat for run in runs}) for algo, runs in runs_by_algo.items() if runs}
    distinct = sorted({repeat for values in repeats.values() for repeat in values})
    if len(distinct) == 1:
        return f"action repeat {distinct[0]}"
    return "action repeat " + ", ".join(f"{algo}: {'/'.join(map(str, values))}" for algo, values in repeats.items())


def _steps_label(steps: float, _position: Any = None) -> str:
    """A tick label for a number of steps: ``950``, ``20k``, ``1.5M``."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(steps) >= scale:
            return f"{steps / scale:g}{suffix}"
    return f"{steps:g}"


def plot_learning_curves(
    curves: dict[str, dict[str, AggregateCurve]],
    runs: dict[str, dict[str, list[Run]]],
    output: str | Path,
    source: str = "eval",
    title: str | None = None,
    y_label: str | None = None,
    legend_outside: bool = False,
) -> Path:
    """
    Draw one panel per env, one line per algorithm (mean, shaded +-1 standard error) and save a PNG.

    :param curves: ``{env_id: {algo: aggregate}}``.
    :param runs: ``{env_id: {algo: runs}}`` (for the action repeat in each title).
    :param output: PNG path (parent folders are created).
    :param source: ``"eval"`` or ``"train"``, for the y label.
    :param title: optional figure title.
    :param y_label: the y axis label, for curves of something else than returns (default: from ``source``).
    :param legend_outside: put each panel's legend to its right (for many lines) instead of inside it.
    :return: the PNG path.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    if not curves:
        raise ValueError("Nothing to plot: no curve given")
    n_panels = len(curves)
    n_cols = min(n_panels, 3)
    n_rows = math.ceil(n_panels / n_cols)
    panel_width = 8.0 if legend_outside else 5.0
    figure = Figure(figsize=(panel_width * n_cols, 3.8 * n_rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(n_rows, n_cols, squeeze=False).ravel()
    if y_label is None:
        y_label = "evaluation return (mean over episodes)" if source == "eval" else "training episode return"
    for ax, (env_id, by_algo) in zip(axes, curves.items(), strict=False):
        # More lines than the default 10-colour cycle: 20 distinct colours, every second line dashed.
        many = len(by_algo) > 10
        for index, (algo, aggregate) in enumerate(by_algo.items()):
            seeds = "run" if aggregate.n_runs == 1 else "runs"
            style = {"color": colormaps["tab20"](index % 20), "linestyle": "--" if index % 2 else "-"} if many else {}
            (line,) = ax.plot(aggregate.env_steps, aggregate.mean, label=f"{algo} ({aggregate.n_runs} {seeds})", **style)
            if aggregate.n_runs == 1:
                continue  # one run has no standard error to shade
            ax.fill_between(
                aggregate.env_steps,
                aggregate.mean - aggregate.sem,
                aggregate.mean + aggregate.sem,
                color=line.get_color(),
                alpha=0.1 if many else 0.25,
                linewidth=0,
            )
        ax.set_title(f"{env_id}\n{_repeat_label(runs.get(env_id, {}))}", fontsize=10)
        ax.set_xlabel("environment steps (agent steps x action repeat)")
        ax.set_ylabel(y_label)
        # Steps as "20k" / "1.5M" ticks: a scientific offset label would collide with the x label.
        ax.xaxis.set_major_formatter(FuncFormatter(_steps_label))
        ax.grid(alpha=0.3)
        if legend_outside:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            ax.legend(fontsize=8)
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    figure.suptitle(title or "mean ± 1 standard error over runs (seeds)", fontsize=11)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=110)
    return output


def _cell(value: Any) -> Any:
    return NOT_AVAILABLE if isinstance(value, float) and math.isnan(value) else value


def write_final_returns_csv(rows: list[dict[str, Any]], output: str | Path) -> Path:
    """
    :param rows: from :func:`sb3_dbc.zoo_logs.final_return_rows`.
    :param output: CSV path (parent folders are created).
    :return: the CSV path. An undefined standard error (a single run) is written as ``n/a``.
    """
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    with open(output, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(FINAL_RETURN_COLUMNS))
        writer.writeheader()
        writer.writerows({key: _cell(value) for key, value in row.items()} for row in rows)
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
    Find runs (:func:`sb3_dbc.zoo_logs.collect_runs`), plot mean +- standard error learning curves and write the
    final-return table.

    :param log_folder: rl_zoo3 log folder.
    :param algos: algorithms to include (a missing one on some env is skipped for that env only).
    :param env_ids: env ids, one panel each.
    :param output: learning-curve PNG.
    :param csv_output: final-return CSV (default: ``output`` with a ``.csv`` suffix).
    :param source: ``"eval"`` or ``"train"``.
    :param action_repeat: override for every run (default: from each run's config).
    :param title: optional figure title.
    :return: PNG path, CSV path and the table rows.
    :raises FileNotFoundError: no run at all.
    """
    collection = collect_runs(log_folder, algos, env_ids, source, action_repeat)
    png = plot_learning_curves(collection.curves, collection.runs, output, source=source, title=title)
    rows = final_return_rows(collection.run_curves, collection.curves)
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
