"""Construction-time checks of DBCSAC's arguments (clear errors before any network or buffer is built)."""

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_dbc.common.torch_layers import TRANSITION_MODELS
from sb3_dbc.objectives.variants import check_variant_arguments

#: Accepted values of ``update_order``.
UPDATE_ORDERS = ("fused", "sequential")
OPTIMIZER_GROUPS = ("actor", "critic", "encoder", "dynamics", "ent_coef")


def _check_int(name: str, value: Any, minimum: int, why: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}{why}, got {value!r}")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"Unknown {name} {value!r}; accepted: {', '.join(choices)}")


def _check_ent_coef(ent_coef: Any) -> None:
    if isinstance(ent_coef, str):
        if ent_coef == "auto":
            return
        try:
            initial = float(ent_coef.split("_", 1)[1]) if ent_coef.startswith("auto_") else None
        except ValueError:
            initial = None
        if initial is None or not initial > 0:
            raise ValueError(f"ent_coef must be a number >= 0, 'auto' or 'auto_<initial value > 0>', got {ent_coef!r}")
    elif not float(ent_coef) >= 0:
        raise ValueError(f"ent_coef must be a number >= 0, 'auto' or 'auto_<initial value > 0>', got {ent_coef!r}")


def check_arguments(
    algo: Any,
    env: Any,
    batch_size: Any,
    tau: float,
    gamma: float,
    learning_rate: Any,
    target_update_interval: Any,
    policy_kwargs: dict[str, Any] | None,
    ent_coef: Any = "auto",
) -> None:
    """Reject bad DBCSAC input at construction, naming the value and what is accepted.

    :param algo: the DBCSAC under construction, with its DBC hyperparameters (the bisimulation variant options
        included) already set as attributes
    :param env: the environment argument (spaces are checked when it has them; an env id is checked by SB3)
    :param batch_size: minibatch size
    :param tau: Polyak rate of the target Q heads
    :param gamma: discount
    :param learning_rate: default learning rate (float or schedule)
    :param target_update_interval: target update period
    :param policy_kwargs: the user's policy keyword arguments
    :param ent_coef: entropy coefficient, a number >= 0 or ``"auto"`` / ``"auto_<initial value > 0>"``
    """
    observation_space = getattr(env, "observation_space", None)
    if observation_space is not None and not isinstance(observation_space, spaces.Box):
        raise ValueError(f"DBCSAC needs a Box observation space (an image or a vector), got {observation_space}")
    action_space = getattr(env, "action_space", None)
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise ValueError(f"DBCSAC needs a continuous (Box) action space, got {action_space}")
    _check_int("batch_size", batch_size, 2, " (the bisimulation loss compares pairs)")
    _check_int("actor_update_freq", algo.actor_update_freq, 1)
    _check_int("target_update_interval", target_update_interval, 1)
    _check_int("ensemble_size", algo.ensemble_size, 1)
    for name, value in (("tau", tau), ("encoder_tau", algo.encoder_tau), ("gamma", gamma)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value}")
    for name, value in (("bisim_coef", algo.bisim_coef), ("dynamics_weight_decay", algo.dynamics_weight_decay)):
        if not value >= 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    _check_ent_coef(ent_coef)
    _check_choice("transition_model", algo.transition_model, TRANSITION_MODELS)
    # bisim_distance (VARIANT_DISTANCES), mico_beta, simsr_reward_scale, latent_max_norm, intrinsic_reward_coef.
    check_variant_arguments(
        algo.bisim_distance, algo.mico_beta, algo.simsr_reward_scale, algo.latent_max_norm, algo.intrinsic_reward_coef
    )
    _check_choice("update_order", algo.update_order, UPDATE_ORDERS)
    lrs = {"learning_rate": learning_rate, "ent_coef_lr": algo.ent_coef_lr}
    lrs.update({f"{group}_lr": getattr(algo, f"{group}_lr") for group in ("actor", "critic", "encoder", "dynamics")})
    for name, value in lrs.items():
        if isinstance(value, (int, float)) and not value > 0:
            raise ValueError(f"{name} must be > 0 (or a schedule), got {value}")
    for group in OPTIMIZER_GROUPS:
        betas = getattr(algo, f"{group}_betas")
        if len(betas) != 2 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"{group}_betas must be two numbers in [0, 1), got {betas}")
    reserved = {"aux_objective_class", "aux_objective_kwargs"} & set(policy_kwargs or {})
    if reserved:
        raise ValueError(
            f"policy_kwargs {sorted(reserved)} are set by DBCSAC from its bisim_*/transition_model arguments; "
            "subclass DBCSAC and override _aux_objective_spec() to use another objective"
        )
    if "betas" in (policy_kwargs or {}).get("optimizer_kwargs", {}):
        raise ValueError("Set Adam betas per network (actor_betas, critic_betas, ...), not in optimizer_kwargs")
