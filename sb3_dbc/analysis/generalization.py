"""Zero-shot generalisation: evaluate a trained model, unchanged, on an env with another background."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_dbc.analysis.encoding import check_model
from sb3_dbc.analysis.rollout import check_spaces_match
from sb3_dbc.common.checks import check_int


def evaluate_zero_shot(
    model: BaseAlgorithm,
    env: gym.Env | VecEnv | Mapping[str, Any],
    n_eval_episodes: int = 10,
    *,
    deterministic: bool = True,
    seed: int | None = None,
) -> dict[str, Any]:
    """Evaluate ``model`` as it is (no training) on another environment, e.g. another distractor.

    Typical uses: a model trained with ``distractor="ideal_gas"`` evaluated with ``distractor="video"``; a model trained
    on some video files evaluated on held-out ones (the two sides of :func:`sb3_dbc.split_video_files`)::

        train_files, eval_files = split_video_files("~/data/kinetics400/train/driving_car")
        evaluate_zero_shot(model, dict(domain="cheetah", task="run", distractor="video", video_files=eval_files))

    :param model: the trained model.
    :param env: an env (gymnasium, or a VecEnv), or the keyword arguments of :func:`sb3_dbc.make_dmc_env` to build
        one (``domain`` and ``task`` included; it is closed afterwards). Its observations must have the training shape
        (same ``image_size``, ``frame_stack``).
    :param n_eval_episodes: episodes to run (>= 1).
    :param deterministic: the policy's deterministic actions (usual for evaluation).
    :param seed: seeds the evaluation env (for built envs: ``make_dmc_env(seed=...)`` unless the kwargs give one).
    :return: ``{"mean_return", "std_return", "episode_returns", "episode_lengths", "n_episodes"}``.
    """
    check_model(model)
    n_eval_episodes = check_int("n_eval_episodes", n_eval_episodes, minimum=1)
    built = isinstance(env, Mapping)
    if built:
        from sb3_dbc.envs.dmc import make_dmc_env

        kwargs = dict(env)  # type: ignore[arg-type]
        missing = [key for key in ("domain", "task") if key not in kwargs]
        if missing:
            raise ValueError(f"env kwargs for make_dmc_env need {missing}; got keys {sorted(kwargs)}.")
        if seed is not None:
            kwargs.setdefault("seed", seed)
        env = make_dmc_env(kwargs.pop("domain"), kwargs.pop("task"), **kwargs)
    if not isinstance(env, (gym.Env, VecEnv)):
        raise TypeError(f"env must be a gymnasium env, a VecEnv or make_dmc_env kwargs (a dict), got {type(env).__name__}.")
    try:
        check_spaces_match(model, env, "evaluation env")  # type: ignore[arg-type]
        if isinstance(env, gym.Env):
            # Monitor records whole-episode returns (evaluate_policy's recommended setup).
            monitored = env if is_wrapped(env, Monitor) else Monitor(env)
            vec_env: VecEnv = DummyVecEnv([lambda: monitored])
        else:
            vec_env = env
        if seed is not None:
            vec_env.seed(seed)
        returns, lengths = evaluate_policy(
            model, vec_env, n_eval_episodes=n_eval_episodes, deterministic=deterministic, return_episode_rewards=True
        )
    finally:
        if built:
            env.close()  # type: ignore[union-attr]
    returns = np.asarray(returns, dtype=np.float64)
    return {
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "episode_returns": returns.tolist(),
        "episode_lengths": [int(length) for length in lengths],  # type: ignore[union-attr]
        "n_episodes": len(returns),
    }
