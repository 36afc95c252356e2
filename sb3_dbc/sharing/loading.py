"""Reading an exported folder: :func:`load_policy` (predict), :func:`model_from_exported` (behind every method's
``from_exported``: continue training), :func:`exported_vec_normalize` and :func:`evaluate_exported`.

Every check runs before anything is built: every file's size and sha256 against ``manifest.json`` (first), the
config's format and classes (looked up in an allow-list, never imported), the weight file's size and sha256 against
``config.json``, its tensors' names, shapes and types against the config and against the policy the config
describes. Reading writes nothing, and nothing is unpickled.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from safetensors import SafetensorError
from safetensors.torch import load as safetensors_load
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_dbc.common.checks import ArgumentTypeError, check_int
from sb3_dbc.common.devices import resolve_device
from sb3_dbc.common.freezing import freeze_encoder
from sb3_dbc.objective_sac.policies import ObjectiveSACPolicy
from sb3_dbc.objective_sac.saving import class_path
from sb3_dbc.sharing.config import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    ExportError,
    allowed_classes,
    shapes_text,
    space_from_json,
    unique_state,
    value_from_json,
)
from sb3_dbc.sharing.folder_checks import config_class
from sb3_dbc.sharing.folder_checks import read_config as read_local_config
from sb3_dbc.sharing.hub import local_folder

#: An sb3-dbc method (ObjectiveSAC or a subclass); named by its SAC base: the methods import this module.
SelfMethod = TypeVar("SelfMethod", bound=SAC)
#: Float types a stored tensor may have in place of the policy's float32 (up-cast exactly on loading).
_FLOAT_STORAGE = ("float32", "bfloat16", "float16")


class _Exported:
    """An exported folder after every check that needs no policy: its config, allowed classes and tensors."""

    def __init__(self, folder: str | os.PathLike, extra_classes: Iterable[type]) -> None:
        self.folder = local_folder(folder)  # an hf:// address: downloaded once, then read as a local folder
        self.config = read_local_config(self.folder)
        self.classes = allowed_classes(extra_classes)
        self.policy_class = config_class(self.config, "policy", self.classes, ObjectiveSACPolicy, "an sb3-dbc policy")
        self.algorithm_class = config_class(self.config, "algorithm", self.classes, SAC, "an sb3-dbc method")
        self.observation_space = space_from_json(self.config["observation_space"], "observation_space")
        self.action_space = space_from_json(self.config["action_space"], "action_space")
        self.policy_kwargs = value_from_json(self.config["policy"].get("kwargs", {}), "policy['kwargs']", self.classes)
        self.tensors = self._read_weights()

    def _read_weights(self) -> dict[str, th.Tensor]:
        weights = self.config["weights"]
        if weights.get("file") != WEIGHTS_FILE:
            raise ExportError(f"{CONFIG_FILE}: weights['file'] must be {WEIGHTS_FILE!r}, got {weights.get('file')!r}")
        path = self.folder / WEIGHTS_FILE
        if not path.is_file():
            raise ExportError(f"{os.fspath(self.folder)!r} has no {WEIGHTS_FILE}: the folder is incomplete")
        data = path.read_bytes()
        if len(data) != weights.get("bytes"):
            raise ExportError(
                f"{path} has {len(data)} bytes, {CONFIG_FILE} says {weights.get('bytes')!r}: the file is truncated or "
                "was replaced"
            )
        if hashlib.sha256(data).hexdigest() != weights.get("sha256"):
            raise ExportError(f"{path} does not match the sha256 in {CONFIG_FILE}: the file was changed or damaged")
        try:
            tensors = safetensors_load(data)
        except (SafetensorError, ValueError) as error:
            raise ExportError(f"{path} is not a valid safetensors file ({error})") from error
        listed = weights["tensors"]
        if set(tensors) != set(listed):
            odd = sorted(set(tensors) ^ set(listed))
            raise ExportError(f"{path} and {CONFIG_FILE} list different tensors ({len(odd)} differ, e.g. {odd[0]})")
        for name, tensor in sorted(tensors.items()):
            shape, dtype = list(tensor.shape), str(tensor.dtype).removeprefix("torch.")
            if shape != listed[name]["shape"] or dtype != listed[name]["dtype"]:
                raise ExportError(
                    f"{path} holds {name} as {dtype} {shapes_text(shape)}, {CONFIG_FILE} says {listed[name]['dtype']} "
                    f"{shapes_text(listed[name]['shape'])}"
                )
        return tensors

    def build_policy(self, device: th.device | str) -> ObjectiveSACPolicy:
        """The policy the config describes, with the folder's weights, in evaluation mode on ``device``."""
        try:
            policy = self.policy_class(
                self.observation_space, self.action_space, self.policy_class._dummy_schedule, **self.policy_kwargs
            )
        except (TypeError, ValueError) as error:
            raise ExportError(
                f"{CONFIG_FILE}: policy['kwargs'] do not build a {self.policy_class.__name__}: {error}"
            ) from error
        self.load_weights(policy)
        policy.set_training_mode(False)
        return policy.to(resolve_device(device))  # a device that is not there warns, as the methods do

    def load_weights(self, policy: ObjectiveSACPolicy) -> None:
        """Copy the folder's tensors into ``policy`` after checking they are exactly the ones it has.

        :raises ExportError: a tensor missing, one the policy has no place for, or one of another shape or type
        """
        expected, aliases = unique_state(policy)
        objective_included = bool(self.config["weights"].get("objective_included", True))
        if not objective_included:
            expected = {name: t for name, t in expected.items() if not name.startswith("aux_objective.")}
        what = f"the {type(policy).__name__} that {CONFIG_FILE} describes"
        missing, unexpected = sorted(set(expected) - set(self.tensors)), sorted(set(self.tensors) - set(expected))
        if missing:
            raise ExportError(f"{WEIGHTS_FILE} lacks {len(missing)} tensors of {what} (e.g. {missing[0]})")
        if unexpected:
            raise ExportError(f"{WEIGHTS_FILE} holds {len(unexpected)} tensors {what} has no place for (e.g. {unexpected[0]})")
        for name, tensor in sorted(self.tensors.items()):  # sorted: the same tensor named on every run
            target = expected[name]
            stored = str(tensor.dtype).removeprefix("torch.")
            same_type = tensor.dtype == target.dtype or (target.dtype == th.float32 and stored in _FLOAT_STORAGE)
            if tuple(tensor.shape) != tuple(target.shape) or not same_type:
                raise ExportError(
                    f"{WEIGHTS_FILE} holds {name} as {stored} {shapes_text(tensor.shape)}, {what} needs "
                    f"{str(target.dtype).removeprefix('torch.')} {shapes_text(target.shape)}"
                )
        state = {name: tensor.to(expected[name].dtype) for name, tensor in self.tensors.items()}
        state.update({alias: state[target] for alias, target in aliases.items() if target in state})
        if not objective_included:  # the objective keeps its fresh initialisation
            state.update({name: t for name, t in policy.state_dict().items() if name.startswith("aux_objective.")})
        policy.load_state_dict(state)


def read_config(folder: str | os.PathLike) -> dict[str, Any]:
    """``config.json`` of an exported folder, or of the folder at an ``hf://ORG/NAME`` address (downloaded first,
    :func:`~sb3_dbc.sharing.hub.download`), after every check of :func:`sb3_dbc.sharing.folder_checks.read_config` (each
    file against the manifest, the format).

    :param folder: a folder written by :func:`~sb3_dbc.sharing.export_policy`, or its ``hf://`` address
    :raises ExportError: what :func:`sb3_dbc.sharing.folder_checks.read_config` and :func:`~sb3_dbc.sharing.hub.download`
        refuse
    """
    return read_local_config(local_folder(folder))


def load_policy(
    folder: str | os.PathLike, device: th.device | str = "auto", extra_classes: Sequence[type] = ()
) -> ObjectiveSACPolicy:
    """The policy of an exported folder, predicting exactly as the exported model did (``policy.predict(obs,
    deterministic=True)``), without unpickling anything or importing any module the folder names.

    The policy reads observations as the env returns them; if the folder records a ``VecNormalize`` normalisation,
    wrap the env with :func:`exported_vec_normalize` first, as the model was.

    :param folder: a folder written by :func:`~sb3_dbc.sharing.export_policy`, or its ``hf://ORG/NAME`` address on
        the Hugging Face Hub (``sb3-dbc push``; downloaded with ``huggingface_hub.snapshot_download``, then checked
        and loaded the same way: needs the ``hub`` extra)
    :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
    :param extra_classes: classes of your own the folder names (an objective, an encoder); only these and the
        allow-list of :func:`~sb3_dbc.sharing.config.allowed_classes` are accepted
    :return: a :class:`~sb3_dbc.objective_sac.ObjectiveSACPolicy` (or subclass) in evaluation mode
    :raises ExportError: one line naming the problem: not an exported folder, a file missing, truncated or changed
        since export, a class outside the allow-list, or tensors that do not match the config
    """
    return _Exported(folder, extra_classes).build_policy(device)


def _check_method(cls: type[SAC], saved: type[SAC], folder: Path) -> None:
    if not (issubclass(cls, saved) and cls.objective_class is saved.objective_class):
        raise ExportError(
            f"{os.fspath(folder)!r} holds a model of {saved.__name__} ({class_path(saved)}), which "
            f"{cls.__name__}.from_exported cannot continue: use {saved.__name__}.from_exported(...)"
        )


def _attach_replay_buffer(model: SAC, replay_buffer: ReplayBuffer) -> None:
    if not isinstance(replay_buffer, ReplayBuffer):
        raise ArgumentTypeError(f"replay_buffer must be an SB3 ReplayBuffer or None, got {type(replay_buffer).__name__}")
    for name in ("observation_space", "action_space"):
        if getattr(replay_buffer, name) != getattr(model, name):
            raise ValueError(
                f"replay_buffer's {name} is {getattr(replay_buffer, name)}, the model's is {getattr(model, name)}: "
                "give a buffer filled on this env"
            )
    if replay_buffer.n_envs != model.n_envs:
        raise ValueError(f"replay_buffer holds transitions of {replay_buffer.n_envs} envs, the model steps {model.n_envs}")
    replay_buffer.device = model.device  # as SB3's load_replay_buffer does
    model.replay_buffer = replay_buffer


def model_from_exported(
    cls: type[SelfMethod],
    folder: str | os.PathLike,
    env: GymEnv,
    replay_buffer: ReplayBuffer | None = None,
    extra_classes: Sequence[type] = (),
    **kwargs: Any,
) -> SelfMethod:
    """A model of ``cls`` built on ``env`` with the exported folder's hyperparameters and weights, to continue
    training: fresh optimizers, the learned entropy coefficient, and an empty replay buffer or ``replay_buffer``.

    The step and update counters start at 0, so the first ``learning_starts`` steps act at random to fill the
    buffer (pass ``learning_starts=0`` with a filled ``replay_buffer``). An encoder frozen at export is frozen again;
    the initial update burst, if it was done, is not done again.

    :param cls: the method (the folder's own class, or a subclass of it training the same objective)
    :param folder: a folder written by :func:`~sb3_dbc.sharing.export_policy`, or its ``hf://ORG/NAME`` address
    :param env: the environment to train on (with the same observation and action spaces)
    :param replay_buffer: transitions to start from (its spaces must be the model's), or ``None`` (empty)
    :param extra_classes: classes of your own the folder names
    :param kwargs: constructor arguments that replace the exported ones (``learning_rate``, ``seed``, ``device``...)
    :return: the model
    :raises ExportError: what :func:`load_policy` refuses, a folder of another method, or an env whose spaces differ
    """
    exported = _Exported(folder, extra_classes)
    _check_method(cls, exported.algorithm_class, exported.folder)
    algorithm = exported.config["algorithm"]
    hyperparameters = value_from_json(algorithm.get("hyperparameters", {}), "algorithm['hyperparameters']", exported.classes)
    policy_kwargs = value_from_json(algorithm.get("policy_kwargs", {}), "algorithm['policy_kwargs']", exported.classes)
    missing = [name for name in algorithm.get("not_exported", []) if name not in kwargs]
    if missing:
        warnings.warn(
            f"{os.fspath(folder)!r} could not record {', '.join(missing)} (no plain JSON form): {cls.__name__} uses "
            "their defaults; pass them to from_exported to set them",
            UserWarning,
            stacklevel=3,
        )
    if exported.config.get("normalization") is not None and not _has_vec_normalize(env):
        raise ExportError(
            f"{os.fspath(folder)!r} was trained on VecNormalize-normalised observations: wrap the env with "
            "sb3_dbc.sharing.exported_vec_normalize(folder, venv) first"
        )
    model = cls(exported.policy_class, env, **{**hyperparameters, "policy_kwargs": policy_kwargs, **kwargs})
    for name, space in (("observation", exported.observation_space), ("action", exported.action_space)):
        if getattr(model.policy, f"{name}_space") != space:
            raise ExportError(
                f"the env's {name} space is {getattr(model.policy, f'{name}_space')}, the exported policy's is {space}: "
                "give the env it was trained on"
            )
    exported.load_weights(model.policy)
    training = exported.config.get("training", {})
    if training.get("log_ent_coef") is not None and model.ent_coef_optimizer is not None and "ent_coef" not in kwargs:
        with th.no_grad():
            model.log_ent_coef.fill_(float(training["log_ent_coef"]))
    model._initial_burst_done = bool(training.get("initial_burst_done", False))
    if not exported.config["weights"].get("objective_included", True) and model.objective.trains_encoder:
        warnings.warn(
            f"{os.fspath(folder)!r} was exported without the objective's networks: {model.objective.__name__} "
            "trains them from a fresh initialisation",
            UserWarning,
            stacklevel=3,
        )
    if training.get("encoder_frozen"):
        freeze_encoder(model)
    if replay_buffer is not None:
        _attach_replay_buffer(model, replay_buffer)
    return model


def _has_vec_normalize(env: Any) -> bool:
    while isinstance(env, VecEnv):
        if isinstance(env, VecNormalize):
            return True
        env = getattr(env, "venv", None)
    return False


def _running_stats(entry: Mapping[str, Any]) -> RunningMeanStd:
    shape = tuple(entry["shape"])
    rms = RunningMeanStd(shape=shape)
    rms.mean = np.asarray(entry["mean"], dtype=np.float64).reshape(shape)
    rms.var = np.asarray(entry["var"], dtype=np.float64).reshape(shape)
    rms.count = float(entry["count"])
    return rms


def exported_vec_normalize(
    folder: str | os.PathLike | Mapping[str, Any], venv: VecEnv, training: bool = False
) -> VecNormalize:
    """``venv`` wrapped in a ``VecNormalize`` with the statistics the folder recorded, as the model was trained.

    :param folder: an exported folder (or its ``config.json`` content)
    :param venv: the vectorised env
    :param training: keep updating the statistics (continued training) or not (evaluation: rewards are then
        returned unnormalised)
    :raises ExportError: the folder records no normalisation
    """
    config = folder if isinstance(folder, Mapping) else read_config(folder)
    norm = config.get("normalization")
    if norm is None:
        raise ExportError("the exported folder records no VecNormalize normalisation: use the env as it is")
    try:
        wrapper = VecNormalize(
            venv,
            training=training,
            norm_obs=norm["norm_obs"],
            norm_reward=norm["norm_reward"] and training,
            clip_obs=norm["clip_obs"],
            clip_reward=norm["clip_reward"],
            gamma=norm["gamma"],
            epsilon=norm["epsilon"],
            norm_obs_keys=norm["norm_obs_keys"],
        )
        obs_rms = norm["obs_rms"]  # None with norm_obs=False: VecNormalize keeps no observation statistics then
        if obs_rms is not None and "shape" in obs_rms:
            wrapper.obs_rms = _running_stats(obs_rms)
        elif obs_rms is not None:
            wrapper.obs_rms = {key: _running_stats(entry) for key, entry in obs_rms.items()}
        wrapper.ret_rms = _running_stats(norm["ret_rms"])
    except (KeyError, TypeError, ValueError) as error:
        raise ExportError(f"{CONFIG_FILE}: its 'normalization' entry is damaged ({type(error).__name__}: {error})") from error
    return wrapper


def _make_env(
    config: Mapping[str, Any], env_id: str | None, env_kwargs: Mapping[str, Any] | None, render_mode: str | None = None
) -> gym.Env:
    if env_id is None:
        env_id = config.get("env", {}).get("id")
        if env_id is None:
            raise ExportError(
                f"{CONFIG_FILE} names no env id (it was exported without one): pass env= (an env, or the id it was trained on)"
            )
    if env_id not in gym.registry:
        raise ExportError(
            f"the env id {env_id!r} is not registered here: import the package that registers it, or pass env= (an "
            "env made as it was trained)"
        )
    recorded = value_from_json(config.get("env", {}).get("kwargs") or {}, "env['kwargs']", {})
    if not isinstance(recorded, dict):
        raise ExportError(f"{CONFIG_FILE}: env['kwargs'] must be a dict of keyword arguments, got {recorded!r}")
    kwargs = {**recorded, **(env_kwargs or {})}
    if render_mode is None:
        return gym.make(env_id, **kwargs)
    try:
        return gym.make(env_id, **kwargs, render_mode=render_mode)
    except TypeError as error:
        if "render_mode" not in str(error):
            raise
        raise ExportError(
            f"{env_id} takes no render_mode (gym.make(..., render_mode={render_mode!r}) refused it), so it cannot "
            "record a video: give an env that renders rgb_array frames"
        ) from error


def exported_env(
    config: Mapping[str, Any],
    observation_space: gym.Space,
    action_space: gym.Space,
    env: GymEnv | str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    render_mode: str | None = None,
) -> tuple[VecEnv, bool]:
    """The env to run an exported policy on: ``env``, or made from the folder's env id (or the id ``env``) with its
    env kwargs (``env_kwargs`` over them), vectorised, normalised as the folder records, and checked against the
    policy's spaces.

    :param config: the folder's ``config.json`` content
    :param observation_space: the policy's observation space
    :param action_space: the policy's action space
    :param render_mode: passed to ``gym.make`` when the env is made here (``"rgb_array"`` for a video)
    :return: ``(venv, made)``: ``made`` when the env was made here (close it after use)
    :raises ExportError: no env id to make one, an id that is not registered, or an env of other spaces
    """
    made = env is None or isinstance(env, str)
    if not made and env_kwargs is not None:
        raise ValueError("env_kwargs configure the env made from an id: give an env or env_kwargs, not both")
    made_env = _make_env(config, env, env_kwargs, render_mode) if made else env  # type: ignore[arg-type]
    venv = BaseAlgorithm._wrap_env(made_env, verbose=0)  # type: ignore[arg-type]
    try:
        if config.get("normalization") is not None and not _has_vec_normalize(venv):
            venv = exported_vec_normalize(config, venv)
        if venv.observation_space != observation_space or venv.action_space != action_space:
            raise ExportError(
                f"the env gives observations {venv.observation_space} and takes actions {venv.action_space}; the "
                f"exported policy reads {observation_space} and acts in {action_space}: give the env it was trained on"
            )
    except BaseException:
        if made:
            venv.close()
        raise
    return venv, made


def evaluate_exported(
    folder: str | os.PathLike,
    env: GymEnv | str | None = None,
    n_episodes: int = 5,
    deterministic: bool = True,
    seed: int | None = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    device: th.device | str = "cpu",
    extra_classes: Sequence[type] = (),
) -> dict[str, Any]:
    """Returns of an exported policy on its env (or ``env``), with its normalisation if it recorded one.

    :param folder: an exported folder, or its ``hf://ORG/NAME`` address
    :param env: the env; ``None``: ``gym.make`` of the folder's env id with its env kwargs; an id (a str): that id
        with the folder's env kwargs (e.g. a distractor variant of the id it was trained on, at the same image size)
    :param n_episodes: episodes to run (>= 1)
    :param deterministic: the mean action (default) or samples
    :param seed: seeds the env (``None``: unseeded)
    :param env_kwargs: keyword arguments that override the folder's (with ``env`` ``None`` or an id)
    :param device: where the policy runs
    :param extra_classes: classes of your own the folder names
    :return: ``{"mean_return", "std_return", "returns", "lengths"}``
    :raises ExportError: what :func:`load_policy` refuses, no env to make, or an env of other spaces
    """
    n_episodes = check_int("n_episodes", n_episodes, 1)
    if env is not None and not isinstance(env, str) and env_kwargs is not None:
        raise ValueError("env_kwargs configure the env made from an id: give an env or env_kwargs, not both")
    folder = local_folder(folder)  # an hf:// address: downloaded once
    exported = _Exported(folder, extra_classes)
    policy = exported.build_policy(device)
    venv, made = exported_env(exported.config, policy.observation_space, policy.action_space, env, env_kwargs)
    try:
        if seed is not None:
            venv.seed(seed)
        returns, lengths = evaluate_policy(policy, venv, n_episodes, deterministic=deterministic, return_episode_rewards=True)
    finally:
        if made:
            venv.close()
    return {
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "returns": returns,
        "lengths": lengths,
    }
