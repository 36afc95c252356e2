"""The scale the bisimulation loss asks of the latent: the reward gaps of the pairs it compares, and its fixed point.

The loss pulls the latent distance of a pair ``(i, j)`` (a batch and a random permutation of it) towards
``gap(r_i, r_j) + c * W(successors of i, successors of j)``. When the successors' pairs are distributed like the pairs
themselves (a stationary replay stream, random pairing), the mean distance at the loss's fixed point is
``E[gap] / (1 - c)``: with the rewards of an action repeat of 8 summed and ``c = 0.99``, a hundred times the mean
reward gap. A latent whose coordinates cannot lie that far apart (a tanh bounds each to [-1, 1]) saturates; an
unbounded one behind a LayerNorm can only get there by growing the LayerNorm's gain.

* :func:`pair_permutation`: the pairs the loss forms, each sample against a random permutation of the batch.
* :func:`pair_reward_gaps`: the reward term of the loss over its pairs, in the loss's own distance.
* :func:`fixed_point_distance`: ``E[gap] / (1 - c)``.
* :func:`coordinate_gap`: the gap ``|z_ik - z_jk|`` per latent coordinate at which the loss's distance is a given value.
* :func:`layer_norm_gain`: the LayerNorm gain at which uncorrelated normalised coordinates are that far apart.
* :func:`latent_scale`: all of these at once for a stream of rewards and one form of the loss.
* :func:`random_action_rewards`: the rewards of uniform random actions (the seed steps' data) on a dm-control task.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from torch.nn import functional as F

from sb3_dbc.common.checks import check_choice, check_int, check_number
from sb3_dbc.losses import DBC_LOSS_FORMS

#: ``E|X - Y|`` for independent standard normal ``X`` and ``Y``: ``2 / sqrt(pi)``.
GAUSSIAN_PAIR_GAP = 2.0 / math.sqrt(math.pi)


def pair_permutation(n: int, seed: int = 0) -> np.ndarray:
    """The partner of each of ``n`` samples in the loss's pairs: a random permutation of the batch (seeded)."""
    n = check_int("n", n, minimum=2, why=" (the loss compares pairs)")
    seed = check_int("seed", seed, minimum=0)
    return np.random.default_rng(seed).permutation(n)


def pair_reward_gaps(rewards: np.ndarray, distance: str = "smooth_l1_per_dim", seed: int = 0) -> np.ndarray:
    """The reward term of the bisimulation target over the loss's pairs: each reward against a random permutation.

    :param rewards: rewards of agent steps (summed over the action repeat, as the replay buffer holds them), 1-d
    :param distance: ``"l1"`` (the paper's Eq. 4: ``|r_i - r_j|``) or ``"smooth_l1_per_dim"`` (the authors' code:
        smooth-L1 of the gap, which :func:`~sb3_dbc.losses.bisimulation_loss` broadcasts to every coordinate)
    :param seed: seeds the permutation
    :return: one gap per reward, in the order of ``rewards``
    """
    distance = check_choice("distance", distance, DBC_LOSS_FORMS)
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 1 or rewards.size < 2:
        raise ValueError(f"rewards must be a 1-d array of at least 2 rewards (the loss compares pairs), got {rewards.shape}")
    if not np.all(np.isfinite(rewards)):
        raise ValueError("rewards must be finite; got NaN or infinity")
    gaps = th.as_tensor(rewards - rewards[pair_permutation(rewards.size, seed)])
    # The loss's own distances: |x| (Eq. 4) or torch's smooth-L1 (the authors' code, as bisimulation_loss computes it).
    return (gaps.abs() if distance == "l1" else F.smooth_l1_loss(gaps, th.zeros_like(gaps), reduction="none")).numpy()


def fixed_point_distance(mean_gap: float, discount: float) -> float:
    """The mean latent distance at the loss's fixed point, ``mean_gap / (1 - discount)``.

    From ``E[d] = E[gap] + c * E[d']`` when the successors' pairs are distributed like the pairs (so ``E[d'] = E[d]``).

    :param mean_gap: the mean reward term over the pairs (:func:`pair_reward_gaps`), >= 0
    :param discount: the bisimulation discount ``c``, in [0, 1)
    """
    mean_gap = check_number("mean_gap", mean_gap, minimum=0.0)
    discount = check_number("discount", discount, minimum=0.0, maximum=1.0, high_open=True)
    return mean_gap / (1.0 - discount)


def coordinate_gap(distance_value: float, distance: str = "smooth_l1_per_dim", latent_dim: int = 50) -> float:
    """The gap ``|z_ik - z_jk|`` per coordinate, the same in every coordinate, at which the loss's distance is a value.

    :param distance_value: the latent distance (e.g. :func:`fixed_point_distance`), >= 0
    :param distance: ``"l1"``: the L1 norm over all ``latent_dim`` coordinates, so ``distance_value / latent_dim``;
        ``"smooth_l1_per_dim"``: each coordinate's own smooth-L1, so its inverse: ``sqrt(2 v)`` below 0.5, ``v + 0.5``
        above
    :param latent_dim: coordinates of the latent (50 in DBC)
    """
    value = check_number("distance_value", distance_value, minimum=0.0)
    distance = check_choice("distance", distance, DBC_LOSS_FORMS)
    latent_dim = check_int("latent_dim", latent_dim, minimum=1)
    if distance == "l1":
        return value / latent_dim
    return math.sqrt(2.0 * value) if value < 0.5 else value + 0.5


def layer_norm_gain(gap: float) -> float:
    """The LayerNorm gain at which two states' normalised coordinates, uncorrelated, differ by ``gap`` on average.

    A LayerNorm's output has unit variance over the coordinates; for two states whose normalised coordinates are
    uncorrelated and near Gaussian, the mean gap per coordinate is ``gain * 2 / sqrt(pi)``. An order of magnitude, not
    a bound: correlated states lie closer.

    :param gap: mean ``|z_ik - z_jk|`` per coordinate (:func:`coordinate_gap`), >= 0
    """
    return check_number("gap", gap, minimum=0.0) / GAUSSIAN_PAIR_GAP


def latent_scale(
    rewards: np.ndarray, discount: float, distance: str = "smooth_l1_per_dim", latent_dim: int = 50, seed: int = 0
) -> dict[str, float]:
    """What the bisimulation loss asks of the latent at its fixed point, on these rewards.

    :param rewards: rewards of agent steps (:func:`pair_reward_gaps`)
    :param discount: the bisimulation discount ``c``, in [0, 1)
    :param distance: the loss's form, ``"l1"`` or ``"smooth_l1_per_dim"``
    :param latent_dim: coordinates of the latent
    :param seed: seeds the pairing
    :return: ``reward_term`` (the mean reward term over the pairs), ``target`` (:func:`fixed_point_distance`),
        ``gap`` (:func:`coordinate_gap`) and ``gain`` (:func:`layer_norm_gain`)
    """
    reward_term = float(pair_reward_gaps(rewards, distance=distance, seed=seed).mean())
    target = fixed_point_distance(reward_term, discount)
    gap = coordinate_gap(target, distance=distance, latent_dim=latent_dim)
    return {"reward_term": reward_term, "target": target, "gap": gap, "gain": layer_norm_gain(gap)}


def random_action_rewards(domain: str, task: str, action_repeat: int, episodes: int = 10, seed: int = 0) -> np.ndarray:
    """Rewards of uniform random actions on a dm-control task from states (nothing rendered), one per agent step.

    What the loss sees in its first updates: the seed steps of every method here are uniform random actions.

    :param domain: dm-control domain, e.g. ``"cartpole"``
    :param task: its task, e.g. ``"swingup"``
    :param action_repeat: inner steps per agent step (their rewards summed), in [1, 32]
    :param episodes: episodes to run, >= 1
    :param seed: seeds the physics and the actions
    """
    from sb3_dbc.envs.dmc import make_dmc_env

    episodes = check_int("episodes", episodes, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    env = make_dmc_env(domain, task, action_repeat=action_repeat, from_pixels=False, seed=seed)
    env.action_space.seed(seed)
    rewards = []
    try:
        for episode in range(episodes):
            env.reset(seed=seed + episode)
            done = False
            while not done:
                _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                rewards.append(float(reward))
                done = terminated or truncated
    finally:
        env.close()
    return np.asarray(rewards)
