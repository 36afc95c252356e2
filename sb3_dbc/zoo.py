"""rl_zoo3 integration: DBCSAC in the zoo's registries, distractor env ids and a fixed experiment manager.

What this module adds to rl_zoo3 2.9.x (:func:`register_zoo` does it):

* ``"dbcsac"`` in ``rl_zoo3.utils.ALGOS`` (the dict ``train``, ``enjoy`` and the experiment manager all share),
  with an Optuna sampler and converter for DBCSAC's own parameters in ``rl_zoo3.hyperparams_opt``; likewise
  ``"objectivesac"`` (:class:`~sb3_dbc.ObjectiveSAC`, any objective: YAML keys ``objective`` and
  ``objective_kwargs``) and the comparison methods of :mod:`sb3_dbc.baselines` under the names of
  ``sb3_dbc.baselines.BASELINES``
  (``"encodersac"``, ``"reconstructionsac"``, ...), whose sampler searches the SAC knobs they share.
* Gymnasium ids with a fixed distractor, one per registered ``sb3_dbc/<domain>-<task>-v0`` id and distractor
  kind: ``sb3_dbc/<domain>-<task>-ideal_gas-v0``, ``sb3_dbc/<domain>-<task>-video-v0``. They are registered with
  all the other ids on ``import sb3_dbc`` (:mod:`sb3_dbc.envs.registration`, re-exported here); stock rl_zoo3
  sees them with ``--gym-packages sb3_dbc`` (its evaluation envs then still miss the YAML ``env_kwargs``).
* :class:`DBCExperimentManager`, an ``ExperimentManager`` that

  - gives the evaluation env the YAML ``env_kwargs`` (rl_zoo3 2.9.2 applies them to the training env only:
    it binds ``eval_env_kwargs`` to the command-line dict before the YAML is read, so evaluation silently ran
    the env's defaults);
  - reads a new YAML key ``eval_env_kwargs``, merged over ``env_kwargs`` for the evaluation env only (for
    example another distractor, to measure generalisation);
  - merges ``--env-kwargs`` / ``--eval-env-kwargs`` over the YAML values key by key (rl_zoo3 replaces the
    whole YAML dict, which drops image size, action repeat and distractor when one key is overridden);
  - accepts an Optuna journal file (``*.log`` or ``*.journal``) or a database URL as ``--storage``, marks each
    trial with the worker that ran it (user attribute ``worker`` = ``"<hostname>:<pid>"``), writes its report
    without pandas (rl_zoo3's needs it; it is not installed) and an optimization-history PNG instead of plotly
    windows;
  - loads ``--trial-id 0`` too (rl_zoo3 tests ``if trial_id:`` and skips trial 0);
  - turns a bad hyperparameter or env keyword argument (a typo in ``-params``, an out-of-range or wrong-type
    ``--env-kwargs`` value), refused by the package's own checks while the envs and the model are built, into a
    :class:`SetupError` naming it, which ``sb3-dbc train`` prints as one line (exit code 2); a setup that fails
    removes the run folder it created (rl_zoo3 leaves an empty ``<env>_<N>`` folder behind).
"""

from __future__ import annotations

import csv
import importlib
import inspect
import linecache
import os
import pickle
import re
import shutil
import socket
import sys
import time
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

import gymnasium as gym
import optuna
from optuna.study import MaxTrialsCallback
from optuna.trial import TrialState
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS

import sb3_dbc
from sb3_dbc.common.checks import close_match_hint
from sb3_dbc.common.extras import require_tensorboard

# The env ids are registered on ``import sb3_dbc`` by sb3_dbc.envs.registration; its names stay importable from here.
from sb3_dbc.envs.registration import DISTRACTOR_ID_KWARGS as DISTRACTOR_ID_KWARGS
from sb3_dbc.envs.registration import base_env_ids as base_env_ids
from sb3_dbc.envs.registration import distractor_env_id as distractor_env_id
from sb3_dbc.envs.registration import register_distractor_env_ids as register_distractor_env_ids

#: Suffixes that mark an Optuna ``--storage`` value as a journal file (rl_zoo3 itself knows only ``.log``).
JOURNAL_SUFFIXES = (".log", ".journal")

#: User attribute set on every Optuna trial: ``"<hostname>:<pid>"`` of the worker that ran it.
WORKER_ATTR = "worker"

#: Folder of the sb3_dbc package: input checks are the errors raised from code inside it.
PACKAGE_DIR = Path(sb3_dbc.__file__).resolve().parent


def register_zoo() -> None:
    """
    Register DBCSAC and its hyperparameter sampler with rl_zoo3 (the env ids are registered on ``import sb3_dbc``).

    Idempotent. rl_zoo3's modules import these dicts by name, so adding keys in place reaches all of them
    (``train``'s ``--algo`` choices are computed when its parser is built, i.e. after this call).
    """
    ALGOS["dbcsac"] = sb3_dbc.DBCSAC
    HYPERPARAMS_SAMPLER["dbcsac"] = sample_dbcsac_params
    HYPERPARAMS_CONVERTER["dbcsac"] = convert_dbcsac_params
    from sb3_dbc.baselines import BASELINES

    for name, algo_class in {"objectivesac": sb3_dbc.ObjectiveSAC, **BASELINES}.items():
        ALGOS[name] = algo_class
        HYPERPARAMS_SAMPLER[name] = sample_objective_sac_params
        HYPERPARAMS_CONVERTER[name] = convert_dbcsac_params


# ----------------------------------------------------------------------------------------------------------------
# Hyperparameter search space
# ----------------------------------------------------------------------------------------------------------------


def sample_dbcsac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Optuna sampler for DBCSAC (rl_zoo3's ``HYPERPARAMS_SAMPLER`` signature).

    Searches the representation-learning knobs around the authors' values (bisim_coef 0.5, encoder_tau 0.05,
    tau 0.01, learning rate 1e-3, batch 128, probabilistic transition model) and leaves the architecture
    (``policy_kwargs``) to the YAML entry: rl_zoo3 replaces, not merges, any ``policy_kwargs`` a sampler returns.

    :param trial: the Optuna trial.
    :param n_actions: action dimension (unused: SAC-style exploration needs no noise object).
    :param n_envs: number of training envs (unused).
    :param additional_args: rl_zoo3's extra arguments (HER flags; unused).
    :return: DBCSAC constructor keyword arguments.
    """
    sampled = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        # 2**5 = 32 .. 2**8 = 256 (the authors used 128; 512 in one natural-video script).
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 8),
        "tau": trial.suggest_float("tau", 0.005, 0.05, log=True),
        "encoder_tau": trial.suggest_float("encoder_tau", 0.01, 0.2, log=True),
        "bisim_coef": trial.suggest_float("bisim_coef", 0.05, 2.0, log=True),
        "transition_model": trial.suggest_categorical("transition_model", ["probabilistic", "deterministic", "ensemble"]),
        "actor_update_freq": trial.suggest_categorical("actor_update_freq", [1, 2]),
    }
    trial.set_user_attr("batch_size", 2 ** sampled["batch_size_pow"])
    return convert_dbcsac_params(sampled)


def sample_objective_sac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Optuna sampler for the comparison methods of :mod:`sb3_dbc.baselines`: the SAC and encoder knobs they share
    with DBCSAC (the ranges of :func:`sample_dbcsac_params`), none of any one objective.

    :param trial: the Optuna trial.
    :param n_actions: action dimension (unused).
    :param n_envs: number of training envs (unused).
    :param additional_args: rl_zoo3's extra arguments (unused).
    :return: constructor keyword arguments.
    """
    sampled = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 8),
        "tau": trial.suggest_float("tau", 0.005, 0.05, log=True),
        "encoder_tau": trial.suggest_float("encoder_tau", 0.01, 0.2, log=True),
        "actor_update_freq": trial.suggest_categorical("actor_update_freq", [1, 2]),
    }
    trial.set_user_attr("batch_size", 2 ** sampled["batch_size_pow"])
    return convert_dbcsac_params(sampled)


def convert_dbcsac_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn sampled Optuna parameters into DBCSAC keyword arguments (rl_zoo3's ``HYPERPARAMS_CONVERTER``).

    :param sampled_params: ``trial.params`` of a trial drawn by :func:`sample_dbcsac_params`.
    :return: constructor keyword arguments (``batch_size_pow`` becomes ``batch_size``).
    """
    hyperparams = dict(sampled_params)
    if "batch_size_pow" in hyperparams:
        hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    return hyperparams


# ----------------------------------------------------------------------------------------------------------------
# Optuna storage
# ----------------------------------------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------------------------------------
# Experiment manager
# ----------------------------------------------------------------------------------------------------------------


class SetupError(ValueError):
    """A hyperparameter or env keyword argument refused while an experiment is set up (before any training)."""


def is_input_check(error: BaseException) -> bool:
    """
    Whether ``error`` is one of the package's own argument checks rather than a bug.

    :param error: an exception that was raised (it must carry its traceback).
    :return: ``True`` if it is a ``ValueError`` / ``TypeError`` raised by an explicit ``raise`` statement in the
        sb3_dbc package (every check of :mod:`sb3_dbc.common.checks` and the constructors' own checks). A
        ``TypeError`` from an operation inside the package, or any error raised in torch, numpy or gymnasium,
        is not a check: it keeps its traceback.
    """
    if not isinstance(error, (ValueError, TypeError)) or error.__traceback__ is None:
        return False
    innermost = error.__traceback__
    while innermost.tb_next is not None:
        innermost = innermost.tb_next
    filename = Path(innermost.tb_frame.f_code.co_filename).resolve()
    line = linecache.getline(str(filename), innermost.tb_lineno).strip()
    return filename.is_relative_to(PACKAGE_DIR) and line.startswith("raise ")


def _unknown_keyword_hint(error: BaseException, entry_point: Any) -> str | None:
    # Python's own "f() got an unexpected keyword argument 'x'": name the accepted ones, with a close match.
    if not isinstance(error, TypeError):
        return None
    match = re.search(r"got an unexpected keyword argument '(\w+)'", str(error))
    if match is None:
        return None
    if isinstance(entry_point, str):
        module, _, name = entry_point.partition(":")
        try:
            entry_point = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            return None
    try:
        parameters = inspect.signature(entry_point).parameters
    except (TypeError, ValueError):
        return None
    accepted = sorted(name for name, p in parameters.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
    name = match.group(1)
    return f"unknown env keyword argument {name!r}{close_match_hint(name, accepted)}; accepted: {', '.join(accepted)}"


def _check_behind(error: BaseException) -> BaseException | None:
    """The package's own check behind ``error`` where Gymnasium re-raised it.

    ``gym.make`` turns a ``TypeError`` of the env creator into a new one of the same type, ``"<message> was raised
    from the environment creator for <id> with kwargs (...)"``, raised from its own code (so not recognised by
    :func:`is_input_check`), with the original as its context.

    :param error: an error raised while an env was made
    :return: the original error if it is one of the package's checks, else ``None``
    """
    original = error.__context__
    if original is None or type(original) is not type(error) or not str(error).startswith(str(original)):
        return None
    return original if is_input_check(original) else None


class _ContinuedRun:
    """Stands in for a resumed model in rl_zoo3's ``learn``: ``learn`` continues the run's counters
    (``reset_num_timesteps=False``); every other attribute is the model's."""

    def __init__(self, model: Any) -> None:
        """:param model: the model loaded from the checkpoint."""
        self._model = model

    def learn(self, total_timesteps: int, **kwargs: Any) -> Any:
        """
        The model's ``learn``, continuing its counters.

        :param total_timesteps: the steps left to the run's total
        :param kwargs: rl_zoo3's other ``learn`` arguments (callbacks, log interval)
        :return: the model
        """
        return self._model.learn(total_timesteps, reset_num_timesteps=False, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "_model":  # not set yet (a copy being made): no endless lookup
            raise AttributeError(name)
        return getattr(self._model, name)


def _as_kwargs(value: Any, what: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise TypeError(f"{what} must be a mapping of keyword arguments, got {type(value).__name__}: {value!r}")
    return dict(value)


class DBCExperimentManager(ExperimentManager):
    """
    rl_zoo3's ``ExperimentManager`` with correct evaluation envs and portable Optuna storage.

    Environment keyword arguments, from lowest to highest priority:

    * training env: YAML ``env_kwargs``, then ``--env-kwargs``;
    * evaluation env: the training env's, then YAML ``eval_env_kwargs``, then ``--eval-env-kwargs``.

    The effective dicts are written to the run's ``config.yml`` and ``args.yml``, so ``enjoy`` (ours or
    rl_zoo3's) rebuilds the training env exactly.
    """

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        cli_env_kwargs = _as_kwargs(self.env_kwargs, "--env-kwargs")
        cli_eval_env_kwargs = _as_kwargs(self._eval_env_kwargs_args, "--eval-env-kwargs")
        # With no command-line env_kwargs, rl_zoo3 leaves the YAML dict alone: we merge it ourselves below.
        self.env_kwargs = {}
        hyperparams, _ = super().read_hyperparameters()
        if self.storage and self.study_name and self.trial_id == 0:
            # rl_zoo3 tests `if self.trial_id:` and so never loads trial 0; load it, then let -params win again.
            hyperparams.update(self.load_trial(self.storage, self.study_name, self.trial_id))
            hyperparams.update(self.custom_hyperparams or {})

        env_kwargs = {**_as_kwargs(hyperparams.get("env_kwargs"), "env_kwargs (YAML)"), **cli_env_kwargs}
        yaml_eval_env_kwargs = _as_kwargs(hyperparams.pop("eval_env_kwargs", None), "eval_env_kwargs (YAML)")
        eval_env_kwargs = {**env_kwargs, **yaml_eval_env_kwargs, **cli_eval_env_kwargs}
        if env_kwargs:
            hyperparams["env_kwargs"] = env_kwargs
        # create_envs(eval_env=True) reads this attribute; _preprocess_hyperparams sets self.env_kwargs.
        self.eval_env_kwargs = eval_env_kwargs
        has_eval_kwargs = bool(yaml_eval_env_kwargs or cli_eval_env_kwargs)
        # enjoy prefers args.yml's env_kwargs over config.yml's, wholesale: store the merged dict there too.
        self.args.env_kwargs = env_kwargs or None
        self.args.eval_env_kwargs = eval_env_kwargs if has_eval_kwargs else None

        # config.yml: the effective hyperparameters (rl_zoo3 saves them unprocessed, sorted).
        saved_hyperparams = dict(hyperparams)
        if has_eval_kwargs:
            saved_hyperparams["eval_env_kwargs"] = eval_env_kwargs
        return hyperparams, OrderedDict(sorted(saved_hyperparams.items()))

    #: ``--checkpoint-freq`` (agent steps summed over the envs; 0: off), ``--keep-checkpoints`` and the original
    #: command line stored in each checkpoint (set by ``sb3-dbc train`` on a subclass, see :func:`resumable_manager`).
    checkpoint_freq: int = 0
    keep_checkpoints: int | None = 2
    command_argv: list[str] | None = None
    #: The run folder ``--resume`` continues, and the manifest of its newest complete checkpoint.
    resume_run: Path | None = None
    resume_manifest: dict[str, Any] | None = None
    _monitors_trimmed = False

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.resume_run is not None:
            # The same run folder, not a new <env>_<id+1>: logs are appended (monitor files too), configs kept.
            self.save_path = str(self.resume_run)
            self.params_path = f"{self.save_path}/{self.env_name}"
            self.monitor_kwargs = {**self.monitor_kwargs, "override_existing": False}

    def create_callbacks(self) -> None:
        super().create_callbacks()
        if self.checkpoint_freq > 0 and not self.optimize_hyperparameters:
            from sb3_dbc.checkpoints import ResumableCheckpoint

            extra = {"cli_argv": list(self.command_argv or [])}
            self.callbacks.append(
                ResumableCheckpoint(
                    Path(self.save_path) / "checkpoints", self.checkpoint_freq, self.keep_checkpoints, verbose=1, extra=extra
                )
            )
        if self.resume_manifest is not None:
            self._restore_callbacks(self.resume_manifest["step"])

    def _restore_callbacks(self, step: int) -> None:
        """Put the callbacks where they were at ``step``: their call counters (evaluation and ``--save-freq``
        schedules) and the evaluations written up to ``step`` (later ones belong to the steps being redone)."""
        from stable_baselines3.common.callbacks import EvalCallback

        for callback in self.callbacks:
            callback.n_calls = step // self.n_envs
            if isinstance(callback, EvalCallback) and callback.log_path is not None:
                path = Path(callback.log_path if callback.log_path.endswith(".npz") else f"{callback.log_path}.npz")
                if not path.is_file():
                    continue
                import numpy as np

                with np.load(path) as saved:
                    keep = saved["timesteps"] <= step
                    callback.evaluations_timesteps = saved["timesteps"][keep].tolist()
                    callback.evaluations_results = saved["results"][keep].tolist()
                    callback.evaluations_length = saved["ep_lengths"][keep].tolist()
                if callback.evaluations_results:
                    means = [float(np.mean(results)) for results in callback.evaluations_results]
                    callback.best_mean_reward = max(means)
                    callback.last_mean_reward = means[-1]

    def _save_config(self, saved_hyperparams: dict[str, Any]) -> None:
        if self.resume_run is not None:
            print(f"Log path: {self.save_path} (resumed: config.yml, args.yml and command.txt are the original run's)")
            return
        super()._save_config(saved_hyperparams)

    def learn(self, model: Any) -> None:
        if self.resume_manifest is None:
            super().learn(model)
            return
        remaining = self.resume_manifest["total_timesteps"] - model.num_timesteps
        if remaining <= 0:
            print(f"The run already reached its {self.resume_manifest['total_timesteps']} timesteps: nothing to resume")
            return
        # rl_zoo3's learn (interrupt handling, closing the envs) with the counters kept: learn(remaining,
        # reset_num_timesteps=False) continues num_timesteps, the update counter and the tensorboard run. A stand-in
        # passes that flag: nothing is set on the model, whose save() (checkpoints, best model) pickles its attributes.
        self.n_timesteps = remaining
        super().learn(_ContinuedRun(model))  # type: ignore[arg-type]

    def setup_experiment(self) -> tuple[Any, dict[str, Any]] | None:
        """
        rl_zoo3's setup (envs, callbacks, model), with the package's refusals of bad input as :class:`SetupError`.

        A setup that fails leaves nothing behind: the run folder it created (``<log folder>/<algo>/<env>_<N>``, with
        the monitor files of its envs) is removed again, and so are the log folders above it that it created.

        :raises SetupError: a hyperparameter (YAML entry or ``-params``) refused by the model's constructor, or an
            env keyword argument refused while an env is made (see :meth:`create_envs`).
        """
        try:  # -tb, for every algorithm (a search turns it off itself)
            require_tensorboard(None if self.optimize_hyperparameters else self.tensorboard_log)
        except ImportError as error:
            raise SetupError(f"-tb {self.tensorboard_log}: {error}") from error
        # The folders this setup creates (none when resuming: the run folder is the user's).
        created = [] if self.resume_run is not None else _missing_folders(Path(self.save_path))
        try:
            result = super().setup_experiment()
        except BaseException as error:
            _remove_created_folders(created)
            if isinstance(error, SetupError) or not isinstance(error, (ValueError, TypeError)) or not is_input_check(error):
                raise
            raise SetupError(f"{self.algo} hyperparameters (config entry and -params): {error}") from error
        if result is None or self.resume_run is None:
            return result
        from sb3_dbc.checkpoints import load_checkpoint

        model, saved_hyperparams = result
        # The model just built from the config is replaced by the checkpoint's, on the same envs.
        checkpoint = Path(self.resume_run) / "checkpoints" / f"step_{self.resume_manifest['step']}"  # type: ignore[index]
        model, _ = load_checkpoint(checkpoint, model.get_env(), algorithm=type(model), device=self.device)
        print(f"Resuming {checkpoint} at step {model.num_timesteps} (a fresh episode starts)")
        return model, saved_hyperparams

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> Any:
        """
        rl_zoo3's ``create_envs``; an env keyword argument refused by the env becomes a :class:`SetupError`.

        :param n_envs: number of envs.
        :param eval_env: make the evaluation env (its keyword arguments).
        :param no_log: no monitor log file.
        :raises SetupError: naming the env, where its keyword arguments come from and the bad one.
        """
        if self.resume_manifest is not None and not (eval_env or no_log or self._monitors_trimmed):
            # Before the monitor files are opened (for appending): cut the episodes after the checkpoint.
            _trim_monitor_files(Path(self.save_path), self.resume_manifest["step"] // n_envs)
            self._monitors_trimmed = True
        try:
            return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        except (ValueError, TypeError) as error:
            what = f"{'evaluation ' if eval_env else ''}env {self.env_name.gym_id}"
            sources = "env_kwargs / eval_env_kwargs (config entry), --env-kwargs / --eval-env-kwargs"
            source = sources if eval_env else "env_kwargs (config entry), --env-kwargs"
            if is_input_check(error):
                raise SetupError(f"{what} ({source}): {error}") from error
            original = _check_behind(error)
            if original is not None:  # one of our checks that Gymnasium re-raised (a wrong-type value)
                raise SetupError(f"{what} ({source}): {original}") from original
            hint = _unknown_keyword_hint(error, gym.spec(self.env_name.gym_id).entry_point)
            if hint is None:
                raise
            raise SetupError(f"{what} ({source}): {hint}") from error

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        study = optuna.load_study(storage=resolve_storage(storage), study_name=study_name)
        params = study.trials[trial_id].params if trial_id is not None else study.best_trial.params
        return HYPERPARAMS_CONVERTER[self.algo](params) if convert else params

    def objective(self, trial: optuna.Trial) -> float:
        trial.set_user_attr(WORKER_ATTR, worker_name())
        return super().objective(trial)

    def hyperparameters_optimization(self) -> None:
        """
        Run (or join) the Optuna study; same flags and report files as rl_zoo3, without pandas or plotly.

        Several processes, on one machine or many, cooperate on one study when they get the same ``--storage``
        and ``--study-name``; ``--n-trials`` counts per process, ``--max-total-trials`` for the whole study.
        """
        if self.verbose > 0:
            print("Optimizing hyperparameters")
        if self.storage is not None and self.study_name is None:
            warnings.warn(
                f"--storage {self.storage} was given without --study-name: Optuna invents a name, and other "
                "workers can only join the study if they pass that name."
            )
        if self.tensorboard_log is not None:
            warnings.warn("Tensorboard log is deactivated when running hyperparameter optimization")
            self.tensorboard_log = None

        sampler = self._create_sampler(self.sampler)
        pruner = self._create_pruner(self.pruner)
        if self.verbose > 0:
            print(f"Sampler: {self.sampler} - Pruner: {self.pruner} - Storage: {self.storage}")
        study = optuna.create_study(
            sampler=sampler,
            pruner=pruner,
            storage=resolve_storage(self.storage),
            study_name=self.study_name,
            load_if_exists=True,
            direction="maximize",
        )
        if "command" not in study.user_attrs:
            study.set_user_attr("command", " ".join(sys.orig_argv))
            for key in sorted(self._hyperparams):
                study.set_user_attr(key, str(self._hyperparams[key]))

        try:
            if self.max_total_trials is not None:
                # Running trials count too, otherwise every worker adds its in-flight trial to the total.
                counted_states = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.PRUNED)
                if len(study.get_trials(states=counted_states)) < self.max_total_trials:
                    study.optimize(
                        self.objective,
                        n_jobs=self.n_jobs,
                        callbacks=[MaxTrialsCallback(self.max_total_trials, states=counted_states)],
                        gc_after_trial=True,
                    )
            else:
                study.optimize(self.objective, n_jobs=self.n_jobs, n_trials=self.n_trials, gc_after_trial=True)
        except KeyboardInterrupt:
            pass

        self._report(study)

    def _report(self, study: optuna.Study) -> None:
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

        report_name = (
            f"report_{self.env_name}_{self.n_trials}-trials-{self.n_timesteps}"
            f"-{self.sampler}-{self.pruner}_{int(time.time())}_{os.getpid()}"
        )
        log_path = os.path.join(self.log_folder, self.algo, report_name)
        os.makedirs(os.path.dirname(log_path), exist_ok=True)
        if self.verbose:
            print(f"Writing report to {log_path}")
        write_trials_csv(trials, f"{log_path}.csv")
        try:
            with open(f"{log_path}.pkl", "wb") as file:
                pickle.dump(study, file)
        except (pickle.PicklingError, TypeError, AttributeError) as error:
            warnings.warn(f"Could not pickle the study ({error}); the CSV report and the storage hold the trials.")

        if self.no_optim_plots or not completed:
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


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, innermost first."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def _remove_created_folders(created: list[Path]) -> None:
    """Remove what a failed setup wrote: the run folder (it did not exist before the setup: everything in it is the
    setup's: config folder, monitor files), then each parent it created, only while it is empty."""
    if not created:
        return
    shutil.rmtree(created[0], ignore_errors=True)
    for folder in created[1:]:
        try:
            folder.rmdir()
        except OSError:  # not empty (another run wrote into it meanwhile) or already gone
            return


def _trim_monitor_files(folder: Path, steps_per_env: int) -> None:
    """Cut each ``*.monitor.csv`` of a resumed run after its last episode that ended by the checkpoint's step.

    The killed run's later episodes are redone by the resumed run; the original file is kept beside it as
    ``<name>.before-resume-<step>``.
    """
    for path in sorted(folder.glob("*.monitor.csv")):
        lines = path.read_text().splitlines(keepends=True)
        if len(lines) < 2:
            continue
        header, rows = lines[:2], lines[2:]
        columns = header[1].strip().split(",")
        length = columns.index("l") if "l" in columns else None
        if length is None:
            continue
        kept, total = [], 0
        for row in rows:
            total += int(float(row.split(",")[length]))
            if total > steps_per_env:
                break
            kept.append(row)
        if len(kept) < len(rows):
            shutil.copy(path, path.with_name(f"{path.name}.before-resume-{steps_per_env}"))
            path.write_text("".join(header + kept))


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
