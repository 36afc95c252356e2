"""Optuna studies shared by several workers: the ``--storage`` value, the worker marker, the report files."""

from __future__ import annotations

import csv
import os
import pickle
import socket
import warnings
from pathlib import Path

import optuna
from optuna.trial import TrialState

__all__ = [
    "JOURNAL_SUFFIXES",
    "WORKER_ATTR",
    "check_storage",
    "report_study",
    "resolve_storage",
    "worker_name",
    "write_trials_csv",
]

#: Suffixes that mark an Optuna ``--storage`` value as a journal file (rl_zoo3 itself knows only ``.log``).
JOURNAL_SUFFIXES = (".log", ".journal")

#: User attribute set on every Optuna trial: ``"<hostname>:<pid>"`` of the worker that ran it.
WORKER_ATTR = "worker"


def check_storage(storage: str | None) -> None:
    """
    :param storage: a ``--storage`` value (see :func:`resolve_storage`).
    :raises ValueError: if it is neither ``None``, a database URL nor a ``*.log`` / ``*.journal`` path; a typo in a
        URL (``sqlite:/x.db``) would otherwise silently become a journal file.
    """
    if storage is None or "://" in storage or storage.endswith(JOURNAL_SUFFIXES):
        return
    raise ValueError(
        f"--storage {storage!r} is neither a database URL (e.g. 'sqlite:///study.db', "
        f"'postgresql://user:password@host/db') nor a journal file path ending in {' or '.join(JOURNAL_SUFFIXES)}"
    )


def resolve_storage(storage: str | None) -> str | optuna.storages.BaseStorage | None:
    """
    Turn a ``--storage`` value into what ``optuna.create_study`` accepts.

    :param storage: ``None`` (in-memory study, one process), a database URL (anything with ``://``, e.g.
        ``sqlite:///study.db`` or ``postgresql://user:pw@host/db``) or a journal file path ending in ``.log`` or
        ``.journal``. Journal files need no database server and work for several processes on one machine or on
        machines sharing the file system (Optuna's symlink lock works over NFS).
    :return: ``None``, the URL unchanged, or a ``JournalStorage`` on that file (parent folders are created).
    """
    check_storage(storage)
    if storage is None or "://" in storage:
        return storage
    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))


def worker_name() -> str:
    """:return: ``"<hostname>:<pid>"``, the marker stored on each trial under :data:`WORKER_ATTR`."""
    return f"{socket.gethostname()}:{os.getpid()}"


def write_trials_csv(trials: list[optuna.trial.FrozenTrial], path: str) -> None:
    """
    Write one row per trial: number, state, value, start/end times, ``params_*`` and ``user_attrs_*`` columns.

    :param trials: frozen trials of a study.
    :param path: CSV file to (over)write.
    """
    param_keys = sorted({key for trial in trials for key in trial.params})
    attr_keys = sorted({key for trial in trials for key in trial.user_attrs})
    header = ["number", "state", "value", "datetime_start", "datetime_complete"]
    header += [f"params_{key}" for key in param_keys] + [f"user_attrs_{key}" for key in attr_keys]
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(header)
        for trial in trials:
            row = [trial.number, trial.state.name, trial.value, trial.datetime_start, trial.datetime_complete]
            row += [trial.params.get(key, "") for key in param_keys]
            row += [trial.user_attrs.get(key, "") for key in attr_keys]
            writer.writerow(row)


def report_study(study: optuna.Study, log_path: str, plot: bool = True, verbose: int = 1) -> None:
    """
    Print the best trial and write the study's report: ``<log_path>.csv`` (:func:`write_trials_csv`), the pickled
    study ``<log_path>.pkl`` and, with ``plot`` and a completed trial, ``<log_path>_history.png``.

    :param study: the study.
    :param log_path: the report files' path without suffix (its folder is created).
    :param plot: draw the optimization history.
    :param verbose: print where the report goes.
    """
    trials = study.trials
    print("Number of finished trials: ", len(trials))
    completed = [trial for trial in trials if trial.state == TrialState.COMPLETE]
    if completed:
        best = study.best_trial
        print(f"Best trial: {best.number} (value {best.value})")
        for key, value in best.params.items():
            print(f"    {key}: {value}")
    else:
        print("No completed trial yet.")

    os.makedirs(os.path.dirname(log_path), exist_ok=True)
    if verbose:
        print(f"Writing report to {log_path}")
    write_trials_csv(trials, f"{log_path}.csv")
    try:
        with open(f"{log_path}.pkl", "wb") as file:
            pickle.dump(study, file)
    except (pickle.PicklingError, TypeError, AttributeError) as error:
        warnings.warn(f"Could not pickle the study ({error}); the CSV report and the storage hold the trials.")

    if not plot or not completed:
        return
    try:
        from optuna.visualization.matplotlib import plot_optimization_history

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            axes = plot_optimization_history(study)
        axes.figure.savefig(f"{log_path}_history.png", dpi=100, bbox_inches="tight")
        import matplotlib.pyplot as plt

        plt.close(axes.figure)
        print(f"Optimization history: {log_path}_history.png")
    except (ImportError, ValueError, RuntimeError) as error:
        warnings.warn(f"Could not plot the optimization history: {error}")
