"""DBCSAC, ObjectiveSAC and the comparison methods in rl_zoo3's registries, with their Optuna search spaces."""

from __future__ import annotations

from typing import Any

import optuna
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS

import sb3_dbc

__all__ = ["convert_dbcsac_params", "register_zoo", "sample_dbcsac_params", "sample_objective_sac_params"]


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
