"""Resumable checkpoints: everything a killed training run needs to continue where it stopped.

A checkpoint is one folder ``<folder>/step_<N>/`` holding

- ``model.zip``: the model with every optimizer state and the update counter (``_n_updates``), ``num_timesteps``
  and ``_episode_num`` (``save()``);
- ``replay_buffer.pkl``: the replay buffer (``save_replay_buffer()``; a :class:`~sb3_dbc.FrameStackReplayBuffer`
  pickles each stored frame once, and only its filled rows while it is not full);
- ``state.pt``: the random states (torch, CUDA, numpy's global generator, Python's ``random``, the model's action
  space, and every numpy generator reachable in the environments' wrapper chains: the env's ``np_random``, the
  distractor sources' generators);
- ``vecnormalize.pkl``: the ``VecNormalize`` statistics, when the model trains on one;
- ``manifest.json``, written last: the step of every part, their sizes, the requested ``total_timesteps``, the
  algorithm and the seed of the resumed run's first episode.

Writes are atomic: the parts go into a hidden temporary folder (``.step_<N>.tmp-<pid>``) that is renamed to
``step_<N>`` once complete, so a kill during a write leaves no folder that looks like a checkpoint; older
checkpoints beyond ``keep_last`` are deleted only after the new one is complete. A write that fails (a part that
cannot be saved, a full disk) removes its temporary folder and raises :class:`CheckpointWriteError` saying what
failed; the complete checkpoints already there are kept.

The episode in progress is not saved. **A resumed run starts a fresh episode**: SB3's ``_last_obs`` is replaced by
the observation of an env reset seeded with the checkpoint's ``episode_seed`` (derived from the model's seed and the
step), so a resumed run is deterministic. It continues exactly an uninterrupted run that also starts a fresh episode
at that step (:func:`start_fresh_episode`), on CPU with ``use_sde=False``.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from sb3_dbc.common.checks import ArgumentTypeError, check_int
from sb3_dbc.objective_sac.saving import _import_class, class_path

__all__ = [
    "CheckpointError",
    "CheckpointWriteError",
    "ResumableCheckpoint",
    "complete_checkpoints",
    "latest_checkpoint",
    "load_checkpoint",
    "resume",
    "start_fresh_episode",
    "write_checkpoint",
]

#: Version of the checkpoint layout (``manifest.json``'s ``format``).
FORMAT = 1
MANIFEST = "manifest.json"
PARTS = {"model": "model.zip", "replay_buffer": "replay_buffer.pkl", "state": "state.pt", "vecnormalize": "vecnormalize.pkl"}
_PREFIX = "step_"
# The attribute a buffer carries while it is pickled: the step it was saved at, checked on load.
_BUFFER_STEP = "_checkpoint_step"
# Objects of these packages are searched for random generators in an env's wrapper chain (not arrays, not torch).
_RNG_PACKAGES = ("sb3_dbc", "gymnasium", "dm_control", "highway_env", "stable_baselines3", "shimmy", "tests", "__main__")
_RNG_SEARCH_DEPTH = 8


class CheckpointError(ValueError):
    """A checkpoint folder that cannot be resumed: missing, incomplete, or with parts from different steps."""


class CheckpointWriteError(RuntimeError):
    """A checkpoint that could not be written (a part that cannot be saved, a full disk); the message says what
    failed. Its temporary folder is removed and the complete checkpoints already in the folder are kept."""


# ----------------------------------------------------------------------------------------------------------------
# Random states
# ----------------------------------------------------------------------------------------------------------------


def _generator_state(value: Any) -> Any:
    if isinstance(value, np.random.Generator):
        return ("generator", value.bit_generator.state)
    if isinstance(value, np.random.RandomState):
        return ("random_state", value.get_state())
    return None


def _set_generator_state(value: Any, saved: tuple[str, Any]) -> bool:
    kind, state = saved
    if kind == "generator" and isinstance(value, np.random.Generator):
        value.bit_generator.state = state
        return True
    if kind == "random_state" and isinstance(value, np.random.RandomState):
        value.set_state(state)
        return True
    return False


def _env_roots(env: VecEnv) -> dict[str, Any]:
    """The objects to search for generators: each sub-env of a DummyVecEnv (under VecEnv wrappers), and the VecEnv."""
    roots: dict[str, Any] = {"vec_env": env}
    inner: Any = env
    while isinstance(inner, VecEnvWrapper):
        inner = inner.venv
    if isinstance(inner, DummyVecEnv):
        roots.update({f"env{i}": sub_env for i, sub_env in enumerate(inner.envs)})
    return roots


def _walk_generators(root: Any) -> dict[str, Any]:
    """``{dotted path: generator}`` for the numpy generators reachable from ``root`` through object attributes
    (wrapper chains, distractor sources, dm-control tasks), ``_RNG_SEARCH_DEPTH`` levels deep."""
    found: dict[str, Any] = {}
    seen: set[int] = set()

    def visit(obj: Any, path: str, depth: int) -> None:
        if id(obj) in seen or depth > _RNG_SEARCH_DEPTH:
            return
        seen.add(id(obj))
        # Create the lazily made generators, so that a fresh env has them to restore into.
        if isinstance(obj, gym.Space):
            obj.np_random  # noqa: B018
        elif isinstance(obj, gym.Env) and not isinstance(obj, gym.Wrapper):  # a wrapper has no generator of its own
            # Gymnasium's own property: an env may override np_random (shimmy's dm-control env returns the task's
            # RandomState), and its `_np_random` would then exist only after a seeded reset: in the saved env, not
            # yet in the fresh one being resumed.
            gym.Env.np_random.fget(obj)  # type: ignore[attr-defined]
        try:
            attributes = vars(obj)
        except TypeError:
            return
        for name, value in sorted(attributes.items()):
            where = f"{path}.{name}" if path else name
            if _generator_state(value) is not None:
                found[where] = value
            elif isinstance(value, dict):
                for key, item in value.items():
                    if isinstance(key, str) and _generator_state(item) is not None:
                        found[f"{where}[{key}]"] = item
            elif type(value).__module__.split(".")[0] in _RNG_PACKAGES and not isinstance(value, type):
                visit(value, where, depth + 1)

    visit(root, "", 0)
    return found


def _env_generators(env: VecEnv | None) -> dict[str, Any]:
    if env is None:
        return {}
    found: dict[str, Any] = {}
    for root_name, root in _env_roots(env).items():
        found.update({f"{root_name}.{path}": gen for path, gen in _walk_generators(root).items()})
    return found


def random_states(model: BaseAlgorithm) -> dict[str, Any]:
    """The random states a run draws from: torch (and CUDA), numpy's global generator, Python's ``random``, the
    model's action space, and the generators reachable in the model's env (:func:`_walk_generators`)."""
    states: dict[str, Any] = {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
        "env": {path: _generator_state(gen) for path, gen in _env_generators(model.get_env()).items()},
    }
    if th.cuda.is_available() and th.cuda.is_initialized():
        states["cuda"] = th.cuda.get_rng_state_all()
    return states


def restore_random_states(model: BaseAlgorithm, states: dict[str, Any]) -> list[str]:
    """Set the random states saved by :func:`random_states`; return the env generators not found in this env."""
    generators = _env_generators(model.get_env())
    missing = []
    for path, saved in states["env"].items():
        if path not in generators or not _set_generator_state(generators[path], saved):
            missing.append(path)
    model.action_space.np_random.bit_generator.state = states["action_space"]
    th.set_rng_state(states["torch"])
    if "cuda" in states and th.cuda.is_available():
        th.cuda.set_rng_state_all(states["cuda"])
    np.random.set_state(states["numpy"])
    random.setstate(states["python"])
    return missing


def episode_seed(model: BaseAlgorithm) -> int:
    """The seed of the fresh episode a run resumed at this step starts with: a function of the model's seed and
    ``num_timesteps`` only, so the resumed run is deterministic."""
    entropy = [0 if model.seed is None else int(model.seed) % 2**32, int(model.num_timesteps)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] % 2**31)


def start_fresh_episode(model: BaseAlgorithm, seed: int) -> None:
    """End the episode in progress and start a fresh one, as a resumed run does: reset the env with ``seed``
    (sub-env ``i`` gets ``seed + i``) and set SB3's ``_last_obs`` (and ``_last_original_obs`` under
    ``VecNormalize``) to its observation.

    The transition before the reset stays in the replay buffer as it was, not marked terminal. Called from a
    callback's ``_on_rollout_start`` at step ``N`` of an uninterrupted run, it makes that run the reference a run
    resumed from step ``N`` continues exactly.

    :param model: the algorithm (its env is reset)
    :param seed: the reset seed (:func:`episode_seed`)
    """
    env = model.get_env()
    if env is None:
        raise ValueError("start_fresh_episode needs a model with an env: pass env= when loading it")
    env.seed(int(seed))
    model._last_obs = env.reset()  # type: ignore[assignment]
    model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        model._last_original_obs = vec_normalize.get_original_obs()
    if model.action_noise is not None:
        model.action_noise.reset()


# ----------------------------------------------------------------------------------------------------------------
# Folders
# ----------------------------------------------------------------------------------------------------------------


def _step_of(path: Path) -> int | None:
    name = path.name
    if not name.startswith(_PREFIX) or not name[len(_PREFIX) :].isdigit():
        return None
    return int(name[len(_PREFIX) :])


def _read_manifest(path: Path) -> dict[str, Any]:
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
        step = _step_of(path)
        if step is None or not path.is_dir():
            continue
        try:
            manifest = _read_manifest(path)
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
    for path in folder.glob(f".{_PREFIX}*.tmp-*"):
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


# ----------------------------------------------------------------------------------------------------------------
# Writing and loading
# ----------------------------------------------------------------------------------------------------------------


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
    final = folder / f"{_PREFIX}{step}"
    temporary = folder / f".{_PREFIX}{step}.tmp-{os.getpid()}"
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
    setattr(buffer, _BUFFER_STEP, step)
    try:
        model.save_replay_buffer(temporary / PARTS["replay_buffer"])
    finally:
        delattr(buffer, _BUFFER_STEP)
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


def _algorithm_class(manifest: dict[str, Any], algorithm: type[BaseAlgorithm] | None, path: Path) -> type[BaseAlgorithm]:
    if algorithm is not None:
        if not (isinstance(algorithm, type) and issubclass(algorithm, BaseAlgorithm)):
            raise ArgumentTypeError(f"algorithm must be an SB3 algorithm class (e.g. sb3_dbc.DBCSAC), got {algorithm!r}")
        return algorithm
    found = _import_class(manifest["algorithm"])
    if not (isinstance(found, type) and issubclass(found, BaseAlgorithm)):
        raise CheckpointError(
            f"{path} was written by {manifest['algorithm']}, which cannot be imported here: pass algorithm=<its class>"
        )
    return found


def load_checkpoint(
    path: str | os.PathLike,
    env: GymEnv,
    algorithm: type[BaseAlgorithm] | None = None,
    device: th.device | str = "auto",
    **load_kwargs: Any,
) -> tuple[OffPolicyAlgorithm, dict[str, Any]]:
    """Load a checkpoint onto ``env``, ready to continue: model, replay buffer, ``VecNormalize`` statistics and
    random states restored, and a fresh episode started (:func:`start_fresh_episode` with the saved seed).

    :param path: a checkpoint folder (``step_<N>``) or a folder of checkpoints (its newest complete one is used)
    :param env: the training environment, built as for the original run (a ``VecNormalize`` gets its statistics)
    :param algorithm: the class to load with (``None``: the class that wrote the checkpoint)
    :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
    :param load_kwargs: passed to the class's ``load`` (``custom_objects``, attributes to change)
    :return: ``(model, manifest)``
    :raises CheckpointError: no complete checkpoint, or parts from different steps
    """
    path = Path(path)
    if _step_of(path) is None:
        path = latest_checkpoint(path)
    manifest = _read_manifest(path)
    step = manifest["step"]
    cls = _algorithm_class(manifest, algorithm, path)
    model = cls.load(path / PARTS["model"], env=env, device=device, **load_kwargs)
    if not isinstance(model, OffPolicyAlgorithm):
        raise CheckpointError(f"{path} holds a {type(model).__name__}, not an off-policy algorithm")
    disagree = {
        "model.num_timesteps": (int(model.num_timesteps), step),
        "model._n_updates": (int(getattr(model, "_n_updates", 0)), manifest["n_updates"]),
    }
    model.load_replay_buffer(path / PARTS["replay_buffer"])
    buffer_step = getattr(model.replay_buffer, _BUFFER_STEP, None)
    if hasattr(model.replay_buffer, _BUFFER_STEP):
        delattr(model.replay_buffer, _BUFFER_STEP)
    disagree["replay buffer step"] = (buffer_step, step)
    state = th.load(path / PARTS["state"], weights_only=False)
    disagree["state step"] = (state["step"], step)
    vec_normalize = model.get_vec_normalize_env()
    if "vecnormalize" in manifest["parts"]:
        with open(path / PARTS["vecnormalize"], "rb") as file:
            statistics = pickle.load(file)
        disagree["vecnormalize step"] = (statistics["step"], step)
        if vec_normalize is None:
            raise CheckpointError(f"{path} was written by a run on VecNormalize: wrap env in VecNormalize to resume it")
        vec_normalize.obs_rms, vec_normalize.ret_rms = statistics["obs_rms"], statistics["ret_rms"]
    elif vec_normalize is not None:
        raise CheckpointError(f"{path} was written by a run without VecNormalize: resume it on an env without one")
    bad = [f"{name} is {found}, expected {expected}" for name, (found, expected) in disagree.items() if found != expected]
    if bad:
        raise CheckpointError(
            f"The parts of {path} disagree (the checkpoint is from step {step}): {'; '.join(bad)}. It mixes parts of "
            "different checkpoints: resume from another one"
        )
    missing = restore_random_states(model, state["random_states"])
    if missing:
        warnings.warn(
            f"Resuming {path}: {len(missing)} random generator(s) of the saved env are not in this env "
            f"({', '.join(missing[:4])}); the fresh episode's seeded reset still makes the run deterministic",
            stacklevel=2,
        )
    start_fresh_episode(model, manifest["episode_seed"])
    return model, manifest


def resume(
    folder: str | os.PathLike,
    env: GymEnv,
    algorithm: type[BaseAlgorithm] | None = None,
    callback: MaybeCallback = None,
    checkpoint: bool = True,
    log_interval: int = 4,
    tb_log_name: str | None = None,
    progress_bar: bool = False,
    device: th.device | str = "auto",
    **load_kwargs: Any,
) -> OffPolicyAlgorithm:
    """Continue a run from the newest complete checkpoint in ``folder`` to its requested ``total_timesteps``.

    The run starts a fresh episode (the one in progress when the checkpoint was written is not saved) and keeps
    writing checkpoints into ``folder`` with the same ``save_freq`` and ``keep_last``. ``learn`` is called with
    ``reset_num_timesteps=False``: ``num_timesteps``, ``_episode_num``, the update counter and the tensorboard run
    continue.

    :param folder: the folder given to :class:`ResumableCheckpoint` (or one ``step_<N>`` checkpoint in it)
    :param env: the training environment, built as for the original run
    :param algorithm: the class to load with (``None``: the class that wrote the checkpoint)
    :param callback: more callbacks for the rest of the run
    :param checkpoint: keep writing checkpoints into ``folder``
    :param log_interval: ``learn``'s ``log_interval``
    :param tb_log_name: ``learn``'s ``tb_log_name`` (``None``: the algorithm's default)
    :param progress_bar: show a progress bar
    :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
    :param load_kwargs: passed to the class's ``load``
    :return: the model, trained to the requested total (returned at once if it was already reached)
    """
    path = Path(folder)
    if _step_of(path) is not None:
        path = path.parent
    model, manifest = load_checkpoint(folder, env, algorithm=algorithm, device=device, **load_kwargs)
    remaining = manifest["total_timesteps"] - int(model.num_timesteps)
    if remaining <= 0:
        return model
    callbacks = [] if callback is None else (list(callback) if isinstance(callback, list) else [callback])
    settings = manifest["extra"].get("callback")
    if checkpoint and settings is not None:
        callbacks.append(
            ResumableCheckpoint(path, settings["save_freq"], keep_last=settings["keep_last"], verbose=settings["verbose"])
        )
    learn_kwargs: dict[str, Any] = {"log_interval": log_interval, "progress_bar": progress_bar}
    if tb_log_name is not None:
        learn_kwargs["tb_log_name"] = tb_log_name
    return model.learn(remaining, callback=callbacks or None, reset_num_timesteps=False, **learn_kwargs)


class ResumableCheckpoint(BaseCallback):
    """Write a resumable checkpoint (:mod:`sb3_dbc.checkpoints`) every ``save_freq`` environment steps.

    Pass it to ``learn``; after a kill, :func:`sb3_dbc.resume` continues from the newest complete one. A checkpoint
    is written at the start of a rollout, after the previous ``train()`` call, so that the model, its update
    counter, ``num_timesteps`` and the replay buffer describe the same moment.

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

    def _on_rollout_start(self) -> None:
        step = int(self.model.num_timesteps)
        if step // self.save_freq > self._last_step // self.save_freq:
            settings = {"save_freq": self.save_freq, "keep_last": self.keep_last, "verbose": self.verbose}
            write_checkpoint(
                self.model,  # type: ignore[arg-type]
                self.folder,
                keep_last=self.keep_last,
                verbose=self.verbose,
                extra={**self.extra, "callback": settings},
            )
            self._last_step = step

    def _on_step(self) -> bool:
        return True
