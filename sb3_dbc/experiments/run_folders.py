"""A run's folder: its stored ``result.json`` (found again only with the same settings), the committed summaries
put back into it, and the lock of the process training it."""

from __future__ import annotations

import json
import os
import platform
import shutil
from collections.abc import Callable, Sequence
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Any


def _settings(spec: dict[str, Any], spec_class: type) -> dict[str, Any]:
    # Everything but the folder: the result is found through the folder, which may be written relative or absolute.
    # (Nor the probes' folders: see below.)
    # A setting added to the spec class after a run was stored reads as its default, so older runs still resume.
    defaults = {
        item.name: item.default_factory() if item.default_factory is not MISSING else item.default  # type: ignore[misc]
        for item in fields(spec_class)
        if item.default is not MISSING or item.default_factory is not MISSING
    }
    settings = {key: value for key, value in {**defaults, **spec}.items() if key != "folder"}
    if isinstance(settings.get("probes"), dict):
        # Probes are found by file name: a clone elsewhere renders (and checks) the same files under another folder.
        settings["probes"] = {name: Path(path).name for name, path in settings["probes"].items()}
    return settings


def load_result(spec: Any) -> dict[str, Any] | None:
    """The stored ``result.json`` of ``spec``'s folder, or ``None`` when the run has not finished.

    :param spec: a :class:`~sb3_dbc.experiments.pixel_run.RunSpec` or another frozen dataclass with a ``folder`` (a
        benchmark's own spec class); its fields are the settings compared with the stored run's ``"spec"``.
    :raises ValueError: the stored run had other settings (its folder aside).
    """
    path = Path(spec.folder) / "result.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    if _settings(result["spec"], type(spec)) != _settings(json.loads(json.dumps(asdict(spec))), type(spec)):
        raise ValueError(
            f"{path} was written by a run with other settings; delete it (or use another --output) to rerun: "
            f"stored {result['spec']}, asked {asdict(spec)}"
        )
    return result


def restore_published(specs: Sequence[Any], published: str | os.PathLike, name: Callable[[Any], str]) -> int:
    """Put committed per-run summaries back into the run folders, so that a fresh clone resumes a sweep instead of
    rerunning it; :func:`load_result` still checks their settings when the sweep loads them.

    :param specs: the sweep's specs (anything with a ``folder``).
    :param published: the folder of the committed summaries, one ``<name(spec)>.json`` per run.
    :param name: a spec's file name there, without ``.json``.
    :return: how many were restored (a run folder that already has its ``result.json`` is left as it is).
    """
    restored = 0
    for spec in specs:
        stored = Path(published) / f"{name(spec)}.json"
        target = Path(spec.folder) / "result.json"
        if stored.is_file() and not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(stored, target)
            restored += 1
    return restored


#: The file in a run's folder that the process training it holds locked.
LOCK_FILE = ".training.lock"


class RunFolderBusy(RuntimeError):
    """Another process holds a run folder's lock (:func:`lock_run_folder`): it is training that run.

    :param folder: the run's folder.
    :param holder: who holds the lock, as its lock file says (``"pid 123 on host"``).
    """

    def __init__(self, folder: str | Path, holder: str) -> None:
        super().__init__(
            f"{folder} is being trained by another process ({holder}): stop it or let it finish before training this "
            "run again (two trainers would write over each other's checkpoints and learning curve)"
        )
        self.folder, self.holder = str(folder), holder

    def __reduce__(self) -> tuple[type, tuple[str, str]]:  # picklable across processes despite its own arguments
        return type(self), (self.folder, self.holder)


@dataclass(frozen=True)
class LeftToAnotherProcess:
    """What a local sweep's worker returns for a run that another process is training
    (:func:`~sb3_dbc.experiments.pool.run_locked`).

    :param folder: the run's folder.
    :param holder: who holds its lock (``"pid 123 on host"``).
    """

    folder: str
    holder: str


def lock_run_folder(folder: str | Path) -> Any:
    """Lock ``folder`` for this process's training (an exclusive ``flock`` on ``<folder>/.training.lock``, which the
    kernel releases when the process ends, however it ends). Without ``fcntl`` (Windows) nothing is locked.

    :return: the open lock file: keep it open while training, then :func:`unlock_run_folder`.
    :raises RunFolderBusy: if another process holds the lock (the message names the folder and that process).
    """
    try:
        import fcntl
    except ImportError:  # Windows
        return None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    handle = open(folder / LOCK_FILE, "a+")  # noqa: SIM115 (held open for the whole run)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "a process"
        handle.close()
        raise RunFolderBusy(folder, holder) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()} on {platform.node()}")
    handle.flush()
    return handle


def unlock_run_folder(handle: Any) -> None:
    """Release a lock of :func:`lock_run_folder` and remove its file."""
    if handle is None:
        return
    Path(handle.name).unlink(missing_ok=True)
    handle.close()
