"""Loading a checkpoint onto a new env, and resuming the run to its requested total."""

from __future__ import annotations

import os
import pickle
import warnings
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_dbc.checkpoints.layout import (
    BUFFER_STEP_ATTRIBUTE,
    PARTS,
    CheckpointError,
    finished_run,
    latest_checkpoint,
    read_manifest,
    step_of,
)
from sb3_dbc.checkpoints.randomness import restore_random_states, start_fresh_episode
from sb3_dbc.checkpoints.writing import ResumableCheckpoint
from sb3_dbc.common.checks import ArgumentTypeError
from sb3_dbc.objective_sac.saving import _import_class

__all__ = ["load_checkpoint", "resume"]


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
    if step_of(path) is None:
        path = latest_checkpoint(path)
    manifest = read_manifest(path)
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
    buffer_step = getattr(model.replay_buffer, BUFFER_STEP_ATTRIBUTE, None)
    if hasattr(model.replay_buffer, BUFFER_STEP_ATTRIBUTE):
        delattr(model.replay_buffer, BUFFER_STEP_ATTRIBUTE)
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

    A run that already reached its total (its newest checkpoint is at its last step, which
    :class:`~sb3_dbc.ResumableCheckpoint` writes when a run ends there) is not trained again: a warning names the
    folder and the step, nothing in ``folder`` changes, and the model of that last checkpoint is returned, also when
    an older ``step_<N>`` of the run is given (with ``checkpoint=False``, which writes nothing, that older checkpoint is
    trained from). Folders written before that last checkpoint existed cannot tell: their run is trained again from
    its newest checkpoint, writing new checkpoints into ``folder``; nothing else is touched.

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
    if step_of(path) is not None:
        path = path.parent
    # A finished run is loaded from its last checkpoint, even if an older one was given, unless nothing is written
    # into its folder (checkpoint=False: training again from the given checkpoint changes nothing there).
    finished = finished_run(path) is not None and (checkpoint or step_of(Path(folder)) is None)
    model, manifest = load_checkpoint(path if finished else folder, env, algorithm=algorithm, device=device, **load_kwargs)
    remaining = manifest["total_timesteps"] - int(model.num_timesteps)
    if remaining <= 0:
        warnings.warn(
            f"{path}: the run already finished at step {int(model.num_timesteps)} (its total_timesteps: "
            f"{manifest['total_timesteps']}); nothing to resume: its last checkpoint's model is returned, nothing is "
            "trained or written",
            stacklevel=2,
        )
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
