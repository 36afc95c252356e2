"""The layout of a checkpoint folder: its parts, its manifest, which ``step_<N>`` folders are complete, and whether the
run they belong to finished."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sb3_dbc.objective_sac.saving import read_saved_data

__all__ = [
    "BUFFER_STEP_ATTRIBUTE",
    "FORMAT",
    "MANIFEST",
    "PARTS",
    "STEP_PREFIX",
    "CheckpointError",
    "complete_checkpoints",
    "finished_run",
    "latest_checkpoint",
    "read_manifest",
    "saved_counters",
    "step_of",
]

#: Version of the checkpoint layout (``manifest.json``'s ``format``).
FORMAT = 1
MANIFEST = "manifest.json"
PARTS = {"model": "model.zip", "replay_buffer": "replay_buffer.pkl", "state": "state.pt", "vecnormalize": "vecnormalize.pkl"}
#: A checkpoint's folder is ``<STEP_PREFIX><step>``.
STEP_PREFIX = "step_"
#: The attribute a buffer carries while it is pickled: the step it was saved at, checked on load.
BUFFER_STEP_ATTRIBUTE = "_checkpoint_step"


class CheckpointError(ValueError):
    """A checkpoint folder that cannot be resumed: missing, incomplete, or with parts from different steps."""


def step_of(path: Path) -> int | None:
    name = path.name
    if not name.startswith(STEP_PREFIX) or not name[len(STEP_PREFIX) :].isdigit():
        return None
    return int(name[len(STEP_PREFIX) :])


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest of checkpoint folder ``path``, checked to be complete: every part it lists is there with the
    size it lists, and every part was written at the manifest's step.

    :raises CheckpointError: naming what is missing or disagrees
    """
    manifest_path = path / MANIFEST
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError as error:
        raise CheckpointError(f"{path} is not a complete checkpoint: it has no {MANIFEST} (a write was cut off)") from error
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CheckpointError(f"{path} is not a complete checkpoint: {MANIFEST} is unreadable ({error})") from error
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or "parts" not in manifest:
        raise CheckpointError(f"{manifest_path} is not a checkpoint manifest of format {FORMAT}")
    step = manifest["step"]
    for part, entry in manifest["parts"].items():
        file = path / entry["file"]
        if not file.is_file():
            raise CheckpointError(f"{path} is not a complete checkpoint: its part {part!r} ({entry['file']}) is missing")
        if file.stat().st_size != entry["bytes"]:
            raise CheckpointError(
                f"{path} is not a complete checkpoint: its part {part!r} ({entry['file']}) has "
                f"{file.stat().st_size} bytes, the manifest says {entry['bytes']} (truncated or replaced)"
            )
        if entry["step"] != step:
            raise CheckpointError(
                f"The parts of {path} disagree: {part!r} is from step {entry['step']}, the checkpoint from step {step}"
            )
    for part in ("model", "replay_buffer", "state"):
        if part not in manifest["parts"]:
            raise CheckpointError(f"{path} is not a complete checkpoint: its manifest lists no {part!r} part")
    return manifest


def complete_checkpoints(folder: str | os.PathLike) -> list[tuple[int, Path]]:
    """The complete checkpoints in ``folder``, oldest first: ``step_<N>`` folders whose manifest lists every part
    present with its size. Temporary folders of a cut-off write and folders without a valid manifest are left out.

    :param folder: the checkpoint folder given to :class:`ResumableCheckpoint`
    :return: ``[(step, path), ...]`` sorted by step
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = []
    for path in folder.iterdir():
        step = step_of(path)
        if step is None or not path.is_dir():
            continue
        try:
            manifest = read_manifest(path)
        except CheckpointError:
            continue
        if manifest["step"] == step:
            found.append((step, path))
    return sorted(found)


def latest_checkpoint(folder: str | os.PathLike) -> Path:
    """The newest complete checkpoint in ``folder``.

    :raises CheckpointError: ``folder`` holds none (the message lists what it holds)
    """
    found = complete_checkpoints(folder)
    if found:
        return found[-1][1]
    folder = Path(folder)
    held = sorted(path.name for path in folder.iterdir()) if folder.is_dir() else None
    what = "does not exist" if held is None else f"holds no complete checkpoint (it holds: {', '.join(held) or 'nothing'})"
    raise CheckpointError(
        f"Cannot resume from {str(folder)!r}: it {what}. Checkpoints are the step_<N> folders written by "
        "sb3_dbc.ResumableCheckpoint (or sb3-dbc train --checkpoint-freq)"
    )


def saved_counters(path: str | os.PathLike) -> dict[str, int] | None:
    """The counters a model zip written by SB3's ``save()`` holds, read from its JSON ``data`` entry (nothing is
    unpickled): ``num_timesteps``, ``n_updates`` and ``n_envs``.

    :param path: the zip (with or without ``.zip``)
    :return: the counters, or ``None`` if there is no such file or it is not a readable model zip
    """
    path = Path(path)
    if not (path.is_file() or path.with_name(f"{path.name}.zip").is_file()):
        return None
    try:
        data, _ = read_saved_data(path)
    except ValueError:  # truncated or not a model zip: it says nothing about the run
        return None
    counters = {
        "num_timesteps": data.get("num_timesteps"),
        "n_updates": data.get("_n_updates", 0),
        "n_envs": data.get("n_envs", 1),
    }
    if not all(isinstance(value, int) for value in counters.values()):
        return None
    return counters


def finished_run(folder: str | os.PathLike, final_model: str | os.PathLike | None = None) -> tuple[int, int] | None:
    """Whether the run that wrote the checkpoints in ``folder`` reached its requested total.

    A run that reaches its total writes a checkpoint at its last step (:class:`~sb3_dbc.ResumableCheckpoint`), so its
    newest checkpoint is at or beyond the ``total_timesteps`` in its manifest. A run without that checkpoint (written
    by an earlier version, or whose last write failed) is recognised by ``final_model``, the model the run saved when
    it ended, if its ``num_timesteps`` reached that total (a run stopped early saves fewer).

    :param folder: the checkpoint folder
    :param final_model: the model zip the run saves at its end (``sb3-dbc train``'s ``<run>/<env>.zip``), if known
    :return: ``(step, total)``: the step it ended at and its requested total; ``None`` if it did not finish (or holds
        no complete checkpoint)
    """
    found = complete_checkpoints(folder)
    if not found:
        return None
    manifest = read_manifest(found[-1][1])
    step, total = int(manifest["step"]), int(manifest["total_timesteps"])
    if step >= total:
        return step, total
    counters = None if final_model is None else saved_counters(final_model)
    if counters is not None and counters["num_timesteps"] >= total:
        return counters["num_timesteps"], total
    return None
