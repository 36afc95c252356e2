"""The experiment manager: rl_zoo3's, with the evaluation env's keyword arguments, resumable runs, setup errors as
one line and Optuna studies shared through a journal file (see :mod:`sb3_dbc.zoo`)."""

from __future__ import annotations

import os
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
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER

from sb3_dbc.common.extras import require_tensorboard
from sb3_dbc.zoo.resuming import ContinuedRun, trim_monitor_files
from sb3_dbc.zoo.setup_checks import (
    SetupError,
    check_behind,
    is_input_check,
    missing_folders,
    remove_created_folders,
    unknown_keyword_hint,
)
from sb3_dbc.zoo.studies import WORKER_ATTR, report_study, resolve_storage, worker_name

__all__ = ["DBCExperimentManager"]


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
    #: command line stored in each checkpoint (set by ``sb3-dbc train`` on a subclass, see
    #: ``sb3_dbc.cli.commands.train_enjoy._resumable_manager``).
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
        super().learn(ContinuedRun(model))  # type: ignore[arg-type]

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
        created = [] if self.resume_run is not None else missing_folders(Path(self.save_path))
        try:
            result = super().setup_experiment()
        except BaseException as error:
            remove_created_folders(created)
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
            trim_monitor_files(Path(self.save_path), self.resume_manifest["step"] // n_envs)
            self._monitors_trimmed = True
        try:
            return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        except (ValueError, TypeError) as error:
            what = f"{'evaluation ' if eval_env else ''}env {self.env_name.gym_id}"
            sources = "env_kwargs / eval_env_kwargs (config entry), --env-kwargs / --eval-env-kwargs"
            source = sources if eval_env else "env_kwargs (config entry), --env-kwargs"
            if is_input_check(error):
                raise SetupError(f"{what} ({source}): {error}") from error
            original = check_behind(error)
            if original is not None:  # one of our checks that Gymnasium re-raised (a wrong-type value)
                raise SetupError(f"{what} ({source}): {original}") from original
            hint = unknown_keyword_hint(error, gym.spec(self.env_name.gym_id).entry_point)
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
        report_name = (
            f"report_{self.env_name}_{self.n_trials}-trials-{self.n_timesteps}"
            f"-{self.sampler}-{self.pruner}_{int(time.time())}_{os.getpid()}"
        )
        report_study(
            study, os.path.join(self.log_folder, self.algo, report_name), plot=not self.no_optim_plots, verbose=self.verbose
        )
