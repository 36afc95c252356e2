"""``sb3-dbc plot`` (learning curves and final returns of rl_zoo3 runs) and ``sb3-dbc envs`` (the registered
``sb3_dbc/*`` ids)."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_dbc.cli.commands.shared import PROG, CLIError, _register_env_ids_quietly


def _plot_gaps(
    log_folder: Path,
    asked: Sequence[str],
    algos: Sequence[str],
    env_ids: Sequence[str],
    rows: Sequence[dict[str, Any]],
    action_repeat: int | None,
) -> list[str]:
    """What ``plot`` was asked for and has no curve of (when none of it has one, ``summarize_runs`` already refused).

    :param log_folder: the log folder.
    :param asked: the algorithms given with ``--algos`` (none: every folder, which is not a request for each).
    :param algos: the algorithms plotted for.
    :param env_ids: the ``--env`` ids.
    :param rows: the final-return rows (a ``"mean"`` row per plotted env and algorithm).
    :param action_repeat: ``--action-repeat``.
    :return: one line per env id without a panel, then per asked-for algorithm missing from some panels.
    """
    from sb3_dbc.zoo_logs import env_folder_name, find_runs

    plotted = {(row["env"], row["algo"]) for row in rows if row["row"] == "mean"}
    no_panel = [env_id for env_id in env_ids if not any((env_id, algo) in plotted for algo in algos)]
    lines = [
        f"no run of {', '.join(algos)} for {env_id} (--env) under {log_folder} has a curve: it has no panel"
        for env_id in no_panel
    ]
    for algo in asked:
        missing = [env_id for env_id in env_ids if env_id not in no_panel and (env_id, algo) not in plotted]
        if not missing:
            continue
        if not (log_folder / algo).is_dir():
            folders = sorted(path.name for path in log_folder.iterdir() if path.is_dir())
            why = f"(it has no folder {algo}; its algorithm folders: {', '.join(folders)})"
        elif any(find_runs(log_folder, algo, env_id, action_repeat) for env_id in missing):
            why = "with a curve (the skipped runs are named above)"
        else:
            why = f"(expected folders like {log_folder / algo / env_folder_name(missing[0])}_1)"
        in_panels = len(env_ids) - len(no_panel)
        left_out = "it is not in the figure" if len(missing) == in_panels else "those panels have no line for it"
        lines.append(f"no run of {algo} (--algos) for {', '.join(missing)} under {log_folder} {why}: {left_out}")
    return lines


def plot_command(argv: Sequence[str]) -> int:
    """``sb3-dbc plot``: learning curves (mean +- standard error over seeds, x in environment steps) and a CSV."""
    from sb3_dbc import plotting
    from sb3_dbc.common.stats import format_mean_sem
    from sb3_dbc.zoo_logs import CURVE_SOURCES, SkippedRunWarning

    parser = argparse.ArgumentParser(
        prog=f"{PROG} plot",
        description="Plot rl_zoo3 runs: one panel per env, one line per algorithm (mean +- 1 standard error over "
        "seeds), x in environment steps (agent steps x action repeat, read from each run's config), and write the "
        "final returns (per run and averaged) to a CSV file.",
    )
    parser.add_argument("-f", "--log-folder", default="logs", help="rl_zoo3 log folder (train -f); default: logs")
    parser.add_argument("--algos", nargs="+", default=None, help="algorithms (default: every folder in the log folder)")
    parser.add_argument("--env", nargs="+", required=True, help="env id(s), one panel each")
    parser.add_argument("-o", "--output", default="learning_curves.png", help="PNG file (default: learning_curves.png)")
    parser.add_argument("--csv", default=None, help="final-return CSV file (default: the PNG path with .csv)")
    parser.add_argument("--source", choices=CURVE_SOURCES, default="eval", help="evaluations (default) or training episodes")
    parser.add_argument("--action-repeat", type=int, default=None, help="override the action repeat of every run")
    parser.add_argument("--title", default=None, help="figure title")
    args = parser.parse_args(list(argv))

    log_folder = Path(args.log_folder)
    if not log_folder.is_dir():
        raise CLIError(f"log folder {log_folder} does not exist")
    algos = args.algos or sorted(path.name for path in log_folder.iterdir() if path.is_dir())
    if not algos:
        raise CLIError(f"log folder {log_folder} holds no algorithm folder")
    if args.action_repeat is not None and args.action_repeat < 1:
        raise CLIError(f"--action-repeat must be >= 1, got {args.action_repeat}")
    _register_env_ids_quietly()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SkippedRunWarning)
            png, csv_path, rows = plotting.summarize_runs(
                log_folder, algos, args.env, args.output, args.csv, args.source, args.action_repeat, args.title
            )
    except (FileNotFoundError, ValueError) as error:
        raise CLIError(str(error)) from error
    # A crashed run is left out, one line each; the other runs are plotted.
    for warning in caught:
        if issubclass(warning.category, SkippedRunWarning):
            print(f"{PROG} plot: warning: {warning.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    for line in _plot_gaps(log_folder, args.algos or [], algos, args.env, rows, args.action_repeat):
        print(f"{PROG} plot: warning: {line}", file=sys.stderr)
    for row in rows:
        if row["row"] == "mean":
            final = format_mean_sem(row["final_return"], row["sem"], separator=" +- ")
            print(
                f"{row['env']} {row['algo']}: final return {final} (sem, "
                f"{row['n_runs']} runs) at {row['env_steps']} env steps (action repeat {row['action_repeat']})"
            )
    print(f"Learning curves: {png}\nFinal returns: {csv_path}")
    return 0


def envs_command(argv: Sequence[str]) -> int:
    """``sb3-dbc envs``: print the registered ``sb3_dbc/*`` Gymnasium ids."""
    argparse.ArgumentParser(prog=f"{PROG} envs", description="List the sb3_dbc/* Gymnasium ids.").parse_args(list(argv))
    for env_id in _register_env_ids_quietly():
        print(env_id)
    return 0
