"""What ObjectiveSAC's ``load`` checks before SB3 rebuilds a model from a zip: that the file is a whole model zip, and
that the class loading it is the one that saved it (or a subclass training the same objective).

SB3's own ``load`` assumes both: a truncated zip fails with ``AssertionError: No data found`` (the outer archive's
directory is gone, and Python's zip reader finds the directory of a ``.pth`` file stored inside it), and a zip of
another algorithm fails deep in a constructor (``unexpected keyword argument 'aux_objective_class'``). These
functions read only the zip's ``data`` entry (JSON) and unpickle at most the policy class and the objective.
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import os
import pathlib
import warnings
import zipfile
import zlib
from collections.abc import Iterable
from typing import Any, TypeVar

import cloudpickle
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_dbc.common.checks import check_bool, check_int
from sb3_dbc.common.freezing import freeze_encoder
from sb3_dbc.objective_sac.optimizers import saved_optimizer_states

#: The saved attribute that names the class that saved a zip (``"module.QualName"``).
SAVED_CLASS_KEY = "_saved_class"
#: Errors of a zip or ``.pth`` file whose bytes are cut or damaged.
CORRUPT_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, json.JSONDecodeError, UnicodeDecodeError)
#: Stable-Baselines3 / sb3-contrib algorithm names where the module name is not the upper-cased class name.
_ALGORITHM_NAMES = {"crossq": "CrossQ", "ppo_recurrent": "RecurrentPPO", "ppo_mask": "MaskablePPO"}


def class_path(cls: type) -> str:
    """``"module.QualName"`` of a class, as stored under :data:`SAVED_CLASS_KEY`."""
    return f"{cls.__module__}.{cls.__qualname__}"


def describe(path: Any) -> str:
    """How a message names the file: its path, or the kind of file object."""
    return repr(os.fspath(path)) if isinstance(path, (str, os.PathLike)) else f"the file object {path!r}"


def _resolve(path: str | os.PathLike) -> pathlib.Path:
    # SB3's open_path: the path as given, else with ".zip" appended.
    given = pathlib.Path(path)
    for candidate in (given, pathlib.Path(f"{given}.zip")):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"No model zip at {os.fspath(path)!r} (nor at {os.fspath(path)!r} + '.zip')")


def read_saved_data(path: str | os.PathLike | io.BufferedIOBase) -> tuple[dict[str, Any], Any]:
    """The raw JSON of a model zip's ``data`` entry (nothing unpickled) and the path or file to load from.

    :param path: a path (with or without ``.zip``) or a seekable file object (left at its start position)
    :return: ``(data, path)``: the path resolved as SB3 resolves it
    :raises ValueError: the file is truncated, corrupt or not a model zip saved by ``save()``
    """
    if isinstance(path, (str, os.PathLike)):
        path = _resolve(path)
    elif not (hasattr(path, "seek") and hasattr(path, "seekable") and path.seekable()):
        return {}, path  # an unseekable stream can be read once only: SB3 reads it unchecked
    start = None if isinstance(path, pathlib.Path) else path.tell()
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                # A cut-off zip loses its directory; the zip reader may then find the one of a .pth file stored inside.
                raise ValueError(
                    f"Cannot load {describe(path)}: the file is truncated or is not a model zip written by save() (no "
                    "'data' and 'policy.pth' entries found)"
                )
            data = json.loads(archive.read("data").decode())
    except CORRUPT_ERRORS as error:
        raise ValueError(
            f"Cannot load {describe(path)}: the file is truncated, corrupt or not a model zip written by save() ({error})"
        ) from error
    finally:
        if start is not None:
            path.seek(start)  # type: ignore[union-attr]
    return data, path


def _unpickle(entry: Any) -> Any:
    """The object of a cloudpickled ``data`` entry, or ``None`` if it cannot be rebuilt here."""
    try:
        return cloudpickle.loads(base64.b64decode(entry[":serialized:"].encode()))
    except Exception:  # a class of a package not installed here, a pickle of another Python: only a hint is lost
        return None


def _import_class(path: str) -> type | None:
    module_name, _, name = path.rpartition(".")
    try:
        return getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError):
        return None


def _other_algorithm(policy_module: str, data: dict[str, Any]) -> str:
    """A best guess at the algorithm that saved a zip, from its policy's module and its saved settings."""
    package, _, rest = policy_module.partition(".")
    algo, _, last = rest.partition(".")
    if policy_module == "stable_baselines3.common.policies":
        return "stable_baselines3.PPO" if "clip_range" in data else "stable_baselines3.A2C"
    if last == "policies" and algo:
        if algo == "td3" and data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0:
            return f"{package}.DDPG"  # DDPG is TD3 with these settings
        return f"{package}.{_ALGORITHM_NAMES.get(algo, algo.upper())}"
    return f"the algorithm whose policy comes from {policy_module}"


def _same_objective_classes(root: type, objective: type) -> list[str]:
    found, stack = [], list(root.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if cls.objective_class is objective:
            found.append(cls.__name__)
    return sorted(set(found))


def check_saved_class(cls: type, data: dict[str, Any], path: Any, policy_base: type, root: type) -> None:
    """Refuse a zip that ``cls`` cannot rebuild: one saved by another algorithm, or by a sibling method.

    ``cls`` loads a zip saved by ``cls`` itself or by a class it derives from that trains the same objective (a user's
    subclass of DBCSAC loads DBCSAC zips). Zips that name no saving class, or one that cannot be imported here, are
    told apart by their policy (an sb3-dbc :class:`ObjectiveSACPolicy` or not) and their objective.

    :param cls: the class whose ``load`` was called
    :param data: the zip's raw ``data`` JSON (:func:`read_saved_data`)
    :param path: the file, for the message
    :param policy_base: :class:`~sb3_dbc.objective_sac.ObjectiveSACPolicy`
    :param root: :class:`~sb3_dbc.ObjectiveSAC`
    :raises ValueError: naming the class that saved the zip and the one to load it with
    """
    if not data:
        return  # an unseekable stream: nothing was read
    where = describe(path)
    saved = data.get(SAVED_CLASS_KEY)
    saved_class = _import_class(saved) if isinstance(saved, str) else None
    if saved_class is not None:
        if not (issubclass(cls, saved_class) and cls.objective_class is saved_class.objective_class):
            name = saved_class.__name__
            raise ValueError(f"{where} was saved by {name} ({saved}), not by {cls.__name__}: load it with {name}.load(...)")
        return
    # No saving class named, or one not importable here (a script's own subclass): the policy and the objective
    # tell what can be loaded.
    policy_entry = data.get("policy_class")
    if not isinstance(policy_entry, dict):
        raise ValueError(f"Cannot load {where}: its data has no policy class; it is not a model zip written by save()")
    policy_class = _unpickle(policy_entry)
    policy_module = getattr(policy_class, "__module__", None) or str(policy_entry.get("__module__", "?"))
    if isinstance(policy_class, type):
        other = not issubclass(policy_class, policy_base)
    else:  # it cannot be unpickled here: only a policy of SB3's own packages is known to be another algorithm's
        other = policy_module.startswith(("stable_baselines3.", "sb3_contrib."))
    if other:
        algorithm = _other_algorithm(policy_module, data)
        policy_name = f"{policy_module}.{policy_class.__qualname__}" if isinstance(policy_class, type) else policy_module
        load_with = f"{algorithm}.load(...)" if not algorithm.startswith("the ") else "that algorithm's load()"
        raise ValueError(
            f"{where} was saved by {algorithm} (its policy is {policy_name}), not by {cls.__name__}, an sb3-dbc "
            f"method: load it with {load_with}"
        )
    # An sb3-dbc zip: its objective must be the one cls trains.
    objective = _unpickle(data["objective"]) if isinstance(data.get("objective"), dict) else None
    if cls.objective_class is not None and isinstance(objective, type) and objective is not cls.objective_class:
        classes = _same_objective_classes(root, objective) or [root.__name__]
        raise ValueError(
            f"{where} was saved by a method training {objective.__name__}, not by {cls.__name__} (which trains "
            f"{cls.objective_class.__name__}): load it with {' or '.join(f'{name}.load(...)' for name in classes)}"
        )


SelfSavingSAC = TypeVar("SelfSavingSAC", bound="SavingSAC")


class SavingSAC(SAC):
    """SB3's SAC with :class:`~sb3_dbc.ObjectiveSAC`'s saving and loading: zips with or without the optimizer states
    (``save(include_optimizers=False)``), checked before loading (:func:`check_saved_class`), an encoder frozen when
    saved frozen again, and ``from_exported``. Its attributes are saved with the model: the class that saved it, whether
    the zip holds the optimizer states, whether they are fresh ones after loading a zip without them (``learn``
    warns), whether :func:`~sb3_dbc.analysis.freeze_encoder` froze the encoder."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        setattr(self, SAVED_CLASS_KEY, class_path(type(self)))
        self._optimizers_saved = True
        self._optimizers_fresh = False
        self.encoder_frozen = False
        super().__init__(*args, **kwargs)

    def learn(
        self: SelfSavingSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfSavingSAC:
        """SB3's ``learn``; the tensorboard run is named after the class unless ``tb_log_name`` is given.

        :param total_timesteps: agent steps to train for (added to ``num_timesteps`` when ``reset_num_timesteps`` is
            ``False``); an integer >= 0 (a float with an integer value, ``1e5``, is taken as that integer)
        :param callback: SB3 callback(s) called at every step
        :param log_interval: episodes between log lines
        :param tb_log_name: the tensorboard run's name (``None``: the class name)
        :param reset_num_timesteps: start the step counter (and the tensorboard run) anew
        :param progress_bar: show a progress bar
        :return: the trained model
        :raises ValueError: ``total_timesteps`` is not an integer >= 0 (SB3 itself silently does nothing for a
            negative one and fails inside its loop for a string)
        """
        if isinstance(total_timesteps, float) and total_timesteps.is_integer():
            total_timesteps = int(total_timesteps)  # learn(1e5), as SB3 accepts it
        total_timesteps = check_int("total_timesteps", total_timesteps, minimum=0, why=" (agent steps to train for)")
        if self._optimizers_fresh:
            warnings.warn(
                f"This {type(self).__name__} was loaded from a zip saved with include_optimizers=False: training "
                "continues with fresh optimizers (Adam's moment estimates start from zero), so it does not continue "
                "the saved run exactly",
                UserWarning,
                stacklevel=2,
            )
            self._optimizers_fresh = False
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
        include_optimizers: bool = True,
    ) -> None:
        """SB3's ``save``; ``include_optimizers=False`` leaves out the optimizer states, for sharing a model.

        The states are most of a pixel model's zip (75 of the 122 MB of a default DBCSAC). A zip without them loads
        as any other and predicts the same; ``learn`` after loading it warns once and trains with fresh optimizers.

        :param path: the file (``.zip`` is appended if missing) or a file object
        :param exclude: attributes to leave out besides the default ones (SB3's meaning)
        :param include: attributes to save although excluded by default (SB3's meaning)
        :param include_optimizers: save every optimizer's state (default), as needed to continue training exactly
        """
        self._optimizers_saved = check_bool("include_optimizers", include_optimizers)
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._optimizers_saved = True

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfSavingSAC],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfSavingSAC:
        """SB3's ``load``, after checking that the file is a whole model zip saved by this class (or by a class it
        derives from that trains the same objective); re-freezes an encoder that was frozen when saved.

        :param path: the file (with or without ``.zip``) or a file object
        :param env: the environment to continue on (``None``: predict only, or the saved one)
        :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
        :param custom_objects: saved attributes to replace instead of unpickling them (SB3's meaning)
        :param print_system_info: print the saving and the current system's versions
        :param force_reset: reset the env before training
        :param kwargs: attributes to change on the loaded model
        :raises ValueError: the file is truncated, corrupt or not a model zip; or another algorithm (SB3's SAC, a
            sibling method such as EncoderSAC for DBCSAC) saved it: the message names it and the class to use
        """
        data, path = read_saved_data(path)
        check_saved_class(cls, data, path, _policy_base(), _root_class())
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except (ValueError, RuntimeError, *CORRUPT_ERRORS) as error:
            # A damaged .pth inside a readable zip: a CRC or decompression error, or torch's own zip reader failing.
            corrupt = isinstance(error, CORRUPT_ERRORS) or isinstance(error.__cause__, CORRUPT_ERRORS)
            if not (corrupt or "PytorchStreamReader" in str(error)):
                raise
            raise ValueError(f"Cannot load {describe(path)}: the file is corrupt ({error.__cause__ or error})") from error
        setattr(model, SAVED_CLASS_KEY, class_path(cls))  # a subclass that loaded its parent's zip saves as itself
        if not model._optimizers_saved:
            model._optimizers_saved = True  # its next save writes the (fresh) optimizer states
            model._optimizers_fresh = True
        if model.encoder_frozen:
            freeze_encoder(model)
        return model

    @classmethod
    def from_exported(
        cls: type[SelfSavingSAC],
        folder: str | pathlib.Path,
        env: GymEnv,
        replay_buffer: ReplayBuffer | None = None,
        **kwargs: Any,
    ) -> SelfSavingSAC:
        """Continue training a folder written by :func:`sb3_dbc.export_policy` (no pickle is read): fresh optimizers,
        and an empty replay buffer or ``replay_buffer``; see :func:`sb3_dbc.sharing.model_from_exported`.

        :param folder: the exported folder, or ``"hf://ORG/NAME[@REVISION]"`` (downloaded from the Hugging Face Hub,
            then checked the same way; the ``hub`` extra)
        :param env: the environment to train on
        :param replay_buffer: transitions to start from (``None``: an empty buffer)
        :param kwargs: ``extra_classes`` and constructor arguments that replace the exported ones
        :return: the model
        """
        from sb3_dbc.sharing.loading import model_from_exported  # noqa: PLC0415  (sharing imports the algorithms)

        return model_from_exported(cls, folder, env, replay_buffer, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_lr_schedules", "_built_lr_schedule", "_input_dtype"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, torch_variables = super()._get_torch_save_params()
        state_dicts = saved_optimizer_states(self, state_dicts)
        if not self._optimizers_saved:
            # save(include_optimizers=False), or loading a zip written so: the networks and variables only.
            state_dicts = [name for name in state_dicts if not isinstance(recursive_getattr(self, name), th.optim.Optimizer)]
        return state_dicts, torch_variables


def _policy_base() -> type:
    from sb3_dbc.objective_sac.policies import ObjectiveSACPolicy  # noqa: PLC0415  (the policy imports nothing of this)

    return ObjectiveSACPolicy


def _root_class() -> type:
    from sb3_dbc.objective_sac.objective_sac import ObjectiveSAC  # noqa: PLC0415  (it derives from SavingSAC)

    return ObjectiveSAC
