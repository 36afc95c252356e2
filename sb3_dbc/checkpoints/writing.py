"""Writing checkpoints, atomically: :func:`write_checkpoint` and the callback that calls it during ``learn``."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_dbc.checkpoints.layout import BUFFER_STEP_ATTRIBUTE, FORMAT, MANIFEST, PARTS, STEP_PREFIX, complete_checkpoints
from sb3_dbc.checkpoints.randomness import episode_seed, random_states
from sb3_dbc.common.checks import ArgumentTypeError, check_int
from sb3_dbc.objective_sac.saving import class_path

__all__ = ["CheckpointWriteError", "ResumableCheckpoint", "write_checkpoint"]


class CheckpointWriteError(RuntimeError):
    """A checkpoint that could not be written (a part that cannot be saved, a full disk); the message says what
    failed. Its temporary folder is removed and the complete checkpoints already in the folder are kept."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temporaries(folder: Path) -> None:
    # A temporary folder of a writer that no longer runs is a cut-off write: it was never a checkpoint.
    for path in folder.glob(f".{STEP_PREFIX}*.tmp-*"):
        pid = path.name.rpartition("-")[2]
        if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def _fsync(path: Path) -> None:
    with open(path, "rb") as file:
        os.fsync(file.fileno())


def _size_text(n_bytes: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.1f} {unit}"
    return f"{n_bytes:.0f} B"


def write_checkpoint(
    model: OffPolicyAlgorithm,
    folder: str | os.PathLike,
    total_timesteps: int | None = None,
    keep_last: int | None = 2,
    verbose: int = 0,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint of ``model`` at its current step into ``folder/step_<num_timesteps>`` (atomically).

    Call it between rollouts (after a ``train()`` call, as :class:`ResumableCheckpoint` does), so that the replay
    buffer, the update counter and ``num_timesteps`` describe the same moment.

    :param model: an off-policy algorithm (any :class:`~sb3_dbc.ObjectiveSAC`, SB3's SAC) with its replay buffer
    :param folder: the checkpoint folder (created if needed)
    :param total_timesteps: the run's requested total, which :func:`resume` continues to (``None``: the total of
        the model's current ``learn`` call)
    :param keep_last: complete checkpoints kept, the new one included (older ones are deleted once the new one is
        complete); ``None`` keeps all
    :param verbose: 1: print the checkpoint's disk use
    :param extra: JSON-serializable data stored in the manifest under ``"extra"`` (the CLI's settings)
    :return: the checkpoint's folder
    """
    if keep_last is not None:
        check_int("keep_last", keep_last, minimum=1)
    if model.replay_buffer is None:
        raise ValueError(f"write_checkpoint needs an off-policy algorithm with a replay buffer, got {type(model).__name__}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(folder)
    step = int(model.num_timesteps)
    total = int(model._total_timesteps if total_timesteps is None else total_timesteps)
    final = folder / f"{STEP_PREFIX}{step}"
    temporary = folder / f".{STEP_PREFIX}{step}.tmp-{os.getpid()}"
    shutil.rmtree(temporary, ignore_errors=True)
    doing = ["creating the temporary folder"]  # what the write was doing, for the message if it fails
    try:
        temporary.mkdir()
        parts, n_transitions = _write_parts(model, temporary, step, total, extra, doing)
        doing[0] = f"renaming {temporary.name} to {final.name}"
        _install(temporary, final)
    except BaseException as error:
        # Nothing is left of the failed write; the complete checkpoints already there are untouched.
        shutil.rmtree(temporary, ignore_errors=True)
        if not isinstance(error, Exception):  # KeyboardInterrupt, SystemExit: cleaned up, passed on
            raise
        kept = [path.name for _, path in complete_checkpoints(folder)]
        raise CheckpointWriteError(
            f"The checkpoint at step {step} could not be written into {folder}: {doing[0]} failed "
            f"({type(error).__name__}: {error}). Its temporary folder was removed; the complete checkpoints "
            f"already there are kept ({', '.join(kept) or 'none'}), so the run can still be resumed from them"
        ) from error
    if keep_last is not None:
        for _, old in complete_checkpoints(folder)[:-keep_last]:
            try:
                shutil.rmtree(old)
            except OSError as error:  # the new checkpoint is complete: a leftover older one is no reason to stop
                warnings.warn(f"Could not delete the older checkpoint {old} (keep_last={keep_last}): {error}", stacklevel=2)
    if verbose >= 1:
        total_bytes = sum(entry["bytes"] for entry in parts.values())
        buffer_bytes = parts["replay_buffer"]["bytes"]
        per = f", {_size_text(buffer_bytes / n_transitions)} per transition" if n_transitions else ""
        print(
            f"Checkpoint at step {step}: {final} ({_size_text(total_bytes)}: model {_size_text(parts['model']['bytes'])}, "
            f"replay buffer {_size_text(buffer_bytes)} for {n_transitions} transitions{per})"
        )
    return final


def _write_parts(
    model: OffPolicyAlgorithm, temporary: Path, step: int, total: int, extra: dict[str, Any] | None, doing: list[str]
) -> tuple[dict[str, Any], int]:
    """Write every part of a checkpoint and its manifest (last) into ``temporary``, each flushed to disk.

    :param model: the model (see :func:`write_checkpoint`)
    :param temporary: the empty temporary folder
    :param step: the model's step
    :param total: the run's requested total
    :param extra: the manifest's ``"extra"``
    :param doing: a one-item list set to what is being written, for the caller's message if a write fails
    :return: the manifest's ``parts`` and the number of stored transitions
    """
    doing[0] = f"saving the model ({PARTS['model']})"
    model.save(temporary / PARTS["model"])
    buffer = model.replay_buffer
    assert buffer is not None  # checked by write_checkpoint
    doing[0] = f"saving the replay buffer ({PARTS['replay_buffer']})"
    setattr(buffer, BUFFER_STEP_ATTRIBUTE, step)
    try:
        model.save_replay_buffer(temporary / PARTS["replay_buffer"])
    finally:
        delattr(buffer, BUFFER_STEP_ATTRIBUTE)
    doing[0] = f"saving the random states ({PARTS['state']})"
    th.save({"step": step, "random_states": random_states(model)}, temporary / PARTS["state"])
    written = ["model", "replay_buffer", "state"]
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        doing[0] = f"saving the VecNormalize statistics ({PARTS['vecnormalize']})"
        with open(temporary / PARTS["vecnormalize"], "wb") as file:
            pickle.dump({"step": step, "obs_rms": vec_normalize.obs_rms, "ret_rms": vec_normalize.ret_rms}, file)
        written.append("vecnormalize")

    doing[0] = "flushing the parts to disk"
    parts = {}
    for part in written:
        path = temporary / PARTS[part]
        _fsync(path)
        parts[part] = {"file": PARTS[part], "step": step, "bytes": path.stat().st_size}
    n_transitions = int(buffer.size() * buffer.n_envs)
    manifest = {
        "format": FORMAT,
        "step": step,
        "total_timesteps": total,
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "episode_num": int(model._episode_num),
        "replay_transitions": n_transitions,
        "episode_seed": episode_seed(model),
        "algorithm": class_path(type(model)),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "parts": parts,
        "extra": extra or {},
    }
    doing[0] = f"writing {MANIFEST}"
    (temporary / MANIFEST).write_text(json.dumps(manifest, indent=2))
    _fsync(temporary / MANIFEST)
    return parts, n_transitions


def _install(temporary: Path, final: Path) -> None:
    """Rename the complete ``temporary`` folder to ``final``.

    A checkpoint already at ``final`` (the same step written again) is moved aside first and deleted only once
    the new one is in place; it is put back if the rename fails.
    """
    if not final.exists():
        os.replace(temporary, final)
        return
    replaced = final.with_name(f".{final.name}.replaced-{os.getpid()}")
    os.replace(final, replaced)
    try:
        os.replace(temporary, final)
    except BaseException:
        os.replace(replaced, final)
        raise
    shutil.rmtree(replaced, ignore_errors=True)


class ResumableCheckpoint(BaseCallback):
    """Write a resumable checkpoint (:mod:`sb3_dbc.checkpoints`) every ``save_freq`` environment steps, and one at the
    last step of a run that reaches its total.

    Pass it to ``learn``; after a kill, :func:`sb3_dbc.resume` continues from the newest complete one. A checkpoint
    is written at the start of a rollout, after the previous ``train()`` call, so that the model, its update
    counter, ``num_timesteps`` and the replay buffer describe the same moment. The checkpoint at the end marks the
    run as finished: resuming it trains nothing and changes nothing (:func:`~sb3_dbc.checkpoints.finished_run`). A
    ``learn`` stopped early (a callback returning ``False``, Ctrl-C) writes none. If that last write fails, a warning
    says so and the run still ends normally (its model is not lost to a full disk).

    :param folder: where the ``step_<N>`` folders go (created if needed)
    :param save_freq: environment steps (summed over the envs) between checkpoints
    :param keep_last: complete checkpoints kept (older ones are deleted once a newer one is complete); ``None``
        keeps all
    :param verbose: 1: print each checkpoint's path and disk use
    :param extra: JSON-serializable data stored in each manifest under ``"extra"``
    """

    def __init__(
        self,
        folder: str | os.PathLike,
        save_freq: int,
        keep_last: int | None = 2,
        verbose: int = 1,
        extra: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(verbose=verbose)
        if not isinstance(folder, (str, os.PathLike)):
            raise ArgumentTypeError(f"folder must be a path (str or os.PathLike), got {folder!r} ({type(folder).__name__})")
        self.folder = Path(folder)
        self.save_freq = check_int("save_freq", save_freq, minimum=1)
        self.keep_last = None if keep_last is None else check_int("keep_last", keep_last, minimum=1, why=" or None (keep all)")
        self.extra = dict(extra or {})
        self._last_step = 0

    def _init_callback(self) -> None:
        if not isinstance(self.model, OffPolicyAlgorithm):
            raise ValueError(
                "ResumableCheckpoint needs an off-policy algorithm (it saves the replay buffer), got "
                f"{type(self.model).__name__}"
            )

    def _on_training_start(self) -> None:
        self._last_step = int(self.model.num_timesteps)
        found = complete_checkpoints(self.folder)
        newer = [step for step, _ in found if step > self._last_step]
        if found and (newer or self._last_step == 0):
            raise ValueError(
                f"The checkpoint folder {str(self.folder)!r} already holds checkpoints of another run (up to step "
                f"{found[-1][0]}; this run is at step {self._last_step}): resume it with sb3_dbc.resume(folder, env), "
                "or give this run an empty folder (nothing is deleted)"
            )

    def _write(self, step: int) -> None:
        settings = {"save_freq": self.save_freq, "keep_last": self.keep_last, "verbose": self.verbose}
        write_checkpoint(
            self.model,  # type: ignore[arg-type]
            self.folder,
            keep_last=self.keep_last,
            verbose=self.verbose,
            extra={**self.extra, "callback": settings},
        )
        self._last_step = step

    def _on_rollout_start(self) -> None:
        step = int(self.model.num_timesteps)
        if step // self.save_freq > self._last_step // self.save_freq:
            self._write(step)

    def _on_training_end(self) -> None:
        # The run's last step, when it reached its total (rl_zoo3 may call this twice, and after a Ctrl-C).
        step, total = int(self.model.num_timesteps), int(self.model._total_timesteps)
        if step < total or step == self._last_step:
            return
        try:
            self._write(step)
        except CheckpointWriteError as error:
            # Training is over: raising would lose the model the caller is about to save.
            warnings.warn(
                f"The run reached its total of {total} steps, but its final checkpoint could not be written ({error}). "
                "Resuming the run would train again from its newest checkpoint",
                stacklevel=2,
            )

    def _on_step(self) -> bool:
        return True
