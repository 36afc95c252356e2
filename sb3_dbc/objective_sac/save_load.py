"""SavingSAC: the learning and saving half of :class:`~sb3_dbc.ObjectiveSAC` (its base class): ``learn``, ``save``
with or without the optimizer states, ``load`` after checking the zip (:mod:`.saving`), ``from_exported``."""

from __future__ import annotations

import io
import pathlib
import warnings
from collections.abc import Iterable
from typing import Any, TypeVar

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_dbc.common.checks import check_bool, check_int
from sb3_dbc.common.freezing import freeze_encoder
from sb3_dbc.objective_sac.optimizers import saved_optimizer_states
from sb3_dbc.objective_sac.policies import ObjectiveSACPolicy
from sb3_dbc.objective_sac.saving import (
    CORRUPT_ERRORS,
    SAVED_CLASS_KEY,
    check_saved_class,
    class_path,
    describe,
    read_saved_data,
)

__all__ = ["SavingSAC"]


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
        check_saved_class(cls, data, path, ObjectiveSACPolicy, _scaffold(cls))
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


def _scaffold(cls: type) -> type:
    """The class of ``cls``'s MRO that derives from :class:`SavingSAC` directly: :class:`~sb3_dbc.ObjectiveSAC`."""
    return next(base for base in cls.__mro__ if SavingSAC in base.__bases__)
