"""Visit states of an environment with a model's policy (or random actions), and find the pieces of our env chain."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_dbc.common.checks import check_choice

#: Accepted ``actions`` names: who picks the actions while states are visited.
ACTION_SOURCES = ("model", "random")

WrapperT = TypeVar("WrapperT", bound=gym.Env)


def as_gym_env(env: gym.Env | VecEnv) -> gym.Env:
    """The single Gymnasium env behind ``env`` (a ``gym.Env``, or a one-env ``DummyVecEnv`` such as ``model.get_env()``)."""
    if isinstance(env, DummyVecEnv):
        if env.num_envs != 1:
            raise ValueError(f"Expected a single environment, got a DummyVecEnv of {env.num_envs}; pass one gymnasium env.")
        return env.envs[0]
    if isinstance(env, VecEnv):
        raise TypeError(
            f"Expected a gymnasium env (e.g. from sb3_dbc.make_dmc_env) or a one-env DummyVecEnv, got {type(env).__name__}."
        )
    if not isinstance(env, gym.Env):
        raise TypeError(f"Expected a gymnasium env (e.g. from sb3_dbc.make_dmc_env), got {type(env).__name__}.")
    return env


def find_wrapper(env: gym.Env, wrapper_class: type[WrapperT]) -> WrapperT | None:
    """The outermost wrapper of class ``wrapper_class`` in ``env``'s chain, or None."""
    current: Any = env
    while current is not None:
        if isinstance(current, wrapper_class):
            return current
        current = getattr(current, "env", None) if isinstance(current, gym.Wrapper) else None
    return None


def check_spaces_match(model: BaseAlgorithm, env: gym.Env, what: str = "env") -> None:
    """Raise a ValueError unless ``env``'s observation and action shapes are the ones ``model`` was built for."""
    model_obs, env_obs = model.observation_space, env.observation_space
    if model_obs.shape != env_obs.shape or getattr(model_obs, "dtype", None) != getattr(env_obs, "dtype", None):
        raise ValueError(
            f"The {what}'s observations {env_obs} do not match the model's {model_obs}: use the same image_size, "
            "frame_stack and from_pixels as in training."
        )
    if model.action_space.shape != env.action_space.shape:
        raise ValueError(
            f"The {what}'s actions {env.action_space} do not match the model's {model.action_space} (another domain?)."
        )


def iter_rollout(
    model: BaseAlgorithm | None,
    env: gym.Env,
    actions: str = "model",
    deterministic: bool = False,
    seed: int | None = None,
) -> Iterator[tuple[np.ndarray, bool]]:
    """Visit states forever: yield ``(observation, is_reset)`` after the first reset and after every step.

    Episodes that end (terminated or truncated) are followed by a reset, whose observation is yielded with
    ``is_reset=True``.

    :param model: the model whose ``predict`` picks the actions (unused with ``actions="random"``).
    :param env: a gymnasium env.
    :param actions: "model" (the model's policy) or "random" (uniform over the action space).
    :param deterministic: with "model": the policy's deterministic action instead of a sample.
    :param seed: seeds the first reset and the random actions.
    """
    check_choice("actions", actions, ACTION_SOURCES)
    if actions == "model" and model is None:
        raise ValueError("actions='model' needs a model.")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    yield obs, True
    while True:
        if actions == "model":
            action, _ = model.predict(obs, deterministic=deterministic)  # type: ignore[union-attr]
        else:
            action = env.action_space.sample()
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
            yield obs, True
        else:
            yield obs, False
