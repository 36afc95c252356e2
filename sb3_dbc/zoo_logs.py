"""Runs and learning curves read from rl_zoo3 log folders, and their mean and standard error over seeds.

rl_zoo3's layout, which ``sb3-dbc train`` keeps::

    <log_folder>/<algo>/<env name>_<run id>/        env name: the env id with "/" replaced by "-"
        evaluations.npz                             EvalCallback: timesteps, results (n_evals, n_episodes)
        0.monitor.csv                               training episodes (r, l, t)
        <env name>/config.yml, args.yml             hyperparameters (env_kwargs) and command-line arguments

SB3 counts *agent* steps (``model.num_timesteps``); with an action repeat of k each agent step is k environment
steps. Aggregated curves are in environment steps, the unit of the DBC paper and most pixel-control papers.
Drawing them is :mod:`sb3_dbc.plotting`'s job; this module only reads files and computes.
"""

from __future__ import annotations

import csv
import inspect
import re
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sb3_dbc.common.checks import check_choice
from sb3_dbc.common.stats import mean_and_sem_along

__all__ = [
    "CURVE_SOURCES",
    "FINAL_RETURN_COLUMNS",
    "AggregateCurve",
    "Curve",
    "Run",
    "RunCollection",
    "SkippedRunWarning",
    "aggregate_curves",
    "collect_runs",
    "default_action_repeat",
    "env_folder_name",
    "final_return_rows",
    "find_runs",
    "load_curve",
    "load_eval_curve",
    "load_train_curve",
    "read_run_file",
]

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
    :param sem: standard error of the mean (sample std / sqrt(n); ``nan`` for a single run).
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
    :param run_path: a run folder holding ``evaluations.npz`` (SB3's EvalCallback writes it at each evaluation).
    :return: mean evaluation return per evaluation, against agent steps.
    :raises FileNotFoundError: no ``evaluations.npz`` (the message gives the possible reasons).
    :raises ValueError: the file cannot be read, or holds no evaluation.
    """
    path = Path(run_path) / "evaluations.npz"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} does not exist: the run crashed or was stopped before its first evaluation, or was trained "
            "without evaluation (--eval-freq <= 0); its training episodes can be plotted (source='train', --source train)"
        )
    try:
        with np.load(path) as data:
            timesteps = np.asarray(data["timesteps"], dtype=np.float64)
            results = np.asarray(data["results"], dtype=np.float64)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as error:
        # A run killed while EvalCallback was writing leaves a truncated file.
        raise ValueError(f"{path} cannot be read ({type(error).__name__}: {error}): it may have been cut short") from error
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
    check_choice("curve source", source, CURVE_SOURCES)
    return load_eval_curve(run.path) if source == "eval" else load_train_curve(run.path)


def aggregate_curves(curves: Sequence[Curve], action_repeats: Sequence[int]) -> AggregateCurve:
    """
    Average curves over runs, in environment steps.

    Each curve's x is converted to environment steps (agent steps x its action repeat); the curves are then
    interpolated linearly onto the union of their x values inside the range that all of them cover, so runs
    evaluated at the same steps are averaged exactly and nothing is extrapolated.

    :param curves: one curve per run.
    :param action_repeats: each run's action repeat, same order.
    :return: mean and standard error over runs (:func:`sb3_dbc.common.stats.mean_and_sem_along`).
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
    mean, sem = mean_and_sem_along(values, axis=0)
    return AggregateCurve(grid, mean, sem, len(curves))


class SkippedRunWarning(UserWarning):
    """A run folder left out of the curves because it has none (e.g. it crashed before its first evaluation)."""


@dataclass(frozen=True)
class RunCollection:
    """
    The runs of several algorithms on several envs, their curves and their aggregates (from :func:`collect_runs`).

    :param runs: ``{env_id: {algo: runs}}`` (the runs with a curve).
    :param run_curves: ``{env_id: {algo: [(run, curve), ...]}}``.
    :param curves: ``{env_id: {algo: aggregate}}``.
    :param skipped: ``(run, reason)`` for each run folder without a readable curve.
    """

    runs: dict[str, dict[str, list[Run]]]
    run_curves: dict[str, dict[str, list[tuple[Run, Curve]]]]
    curves: dict[str, dict[str, AggregateCurve]]
    skipped: tuple[tuple[Run, str], ...] = ()


def collect_runs(
    log_folder: str | Path,
    algos: Sequence[str],
    env_ids: Sequence[str],
    source: str = "eval",
    action_repeat: int | None = None,
) -> RunCollection:
    """
    Find the runs of each (env, algo), read their curves and aggregate them over runs.

    A run folder without a curve (no ``evaluations.npz``: the run crashed or was stopped before its first
    evaluation; an unreadable file; with ``source="train"`` no finished episode) is left out with a
    :class:`SkippedRunWarning` naming it and the reason, and listed in ``skipped``: one failed seed does not hide
    the others.

    :param log_folder: rl_zoo3 log folder.
    :param algos: algorithms to include (a missing one on some env is skipped for that env only).
    :param env_ids: env ids.
    :param source: ``"eval"`` or ``"train"``.
    :param action_repeat: override for every run (default: from each run's config).
    :return: runs, curves and aggregates; envs and algorithms keep the given order.
    :raises FileNotFoundError: no run at all (the message names the folder that was expected), or no run with a
        curve (the message names each run folder and why it has none).
    """
    check_choice("curve source", source, CURVE_SOURCES)
    runs: dict[str, dict[str, list[Run]]] = {}
    run_curves: dict[str, dict[str, list[tuple[Run, Curve]]]] = {}
    curves: dict[str, dict[str, AggregateCurve]] = {}
    skipped: list[tuple[Run, str]] = []
    for env_id in env_ids:
        for algo in algos:
            pairs = []
            for run in find_runs(log_folder, algo, env_id, action_repeat):
                try:
                    pairs.append((run, load_curve(run, source)))
                except (FileNotFoundError, ValueError) as error:
                    skipped.append((run, str(error)))
                    warnings.warn(f"Skipped run {run.path}: {error}", SkippedRunWarning, stacklevel=2)
            if not pairs:
                continue
            runs.setdefault(env_id, {})[algo] = [run for run, _ in pairs]
            run_curves.setdefault(env_id, {})[algo] = pairs
            curves.setdefault(env_id, {})[algo] = aggregate_curves(
                [curve for _, curve in pairs], [run.action_repeat for run, _ in pairs]
            )
    if not curves and skipped:
        reasons = "; ".join(reason for _, reason in skipped)  # each names its run folder
        raise FileNotFoundError(f"No run of {list(algos)} on {list(env_ids)} under {log_folder} has a curve ({reasons})")
    if not curves:
        raise FileNotFoundError(
            f"No run of {list(algos)} on {list(env_ids)} under {log_folder} "
            f"(expected folders like {Path(log_folder) / algos[0] / (env_folder_name(env_ids[0]) + '_1')})"
        )
    return RunCollection(runs, run_curves, curves, tuple(skipped))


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
    (the last point of the aggregate curve: the largest step every run reached; its ``sem`` is ``nan`` for a single
    run).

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
