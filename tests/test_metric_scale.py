"""sb3_dbc.analysis.metric_scale and benchmarks/bisim_scale.py: the latent scale the bisimulation loss asks for."""

import math

import numpy as np
import pytest
import torch as th
from benchmark_modules import load_benchmark
from torch.nn import functional as F

from sb3_dbc.analysis import metric_scale
from sb3_dbc.analysis.metric_scale import (
    GAUSSIAN_PAIR_GAP,
    coordinate_gap,
    fixed_point_distance,
    layer_norm_gain,
    pair_reward_gaps,
    random_action_rewards,
)


def test_reward_gaps_pair_each_reward_with_a_permutation_in_the_losss_distance():
    rewards = np.array([0.0, 0.5, 3.0])
    # default_rng(0).permutation(3) is [2, 0, 1]: the pairs (0, 3), (0.5, 0), (3, 0.5).
    assert np.random.default_rng(0).permutation(3).tolist() == [2, 0, 1]
    np.testing.assert_allclose(pair_reward_gaps(rewards, distance="l1", seed=0), [3.0, 0.5, 2.5])
    # Smooth-L1 (beta 1): 0.5 x^2 below 1, |x| - 0.5 above.
    np.testing.assert_allclose(pair_reward_gaps(rewards, distance="smooth_l1_per_dim", seed=0), [2.5, 0.125, 2.0])


def test_the_pairs_are_a_seeded_permutation_of_the_batch():
    np.testing.assert_array_equal(metric_scale.pair_permutation(4, seed=0), [2, 0, 1, 3])
    assert sorted(metric_scale.pair_permutation(50, seed=7)) == list(range(50))
    with pytest.raises(ValueError, match="n must be an integer >= 2 .*pairs.*got 1"):
        metric_scale.pair_permutation(1)


@pytest.mark.parametrize(
    ("rewards", "match"),
    [(np.zeros((2, 2)), r"1-d array .* got \(2, 2\)"), (np.zeros(1), r"at least 2 .* got \(1,\)"), ([0.0, np.nan], "finite")],
)
def test_reward_gaps_refuse_what_is_not_a_reward_stream(rewards, match):
    with pytest.raises(ValueError, match=match):
        pair_reward_gaps(rewards)


def test_reward_gaps_name_the_accepted_distances():
    with pytest.raises(ValueError, match="'huber'.*l1"):
        pair_reward_gaps(np.zeros(3), distance="huber")


def test_the_fixed_point_is_the_mean_gap_over_one_minus_the_discount():
    assert fixed_point_distance(1.5, 0.5) == pytest.approx(3.0)
    assert fixed_point_distance(2.0, 0.99) == pytest.approx(200.0)
    assert fixed_point_distance(2.0, 0.0) == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"discount must be a number in \[0.0, 1.0\), got 1.0"):
        fixed_point_distance(1.0, 1.0)
    with pytest.raises(ValueError, match="mean_gap .* got -1"):
        fixed_point_distance(-1.0, 0.5)


def test_the_fixed_point_matches_the_recursion_on_a_stationary_stream():
    # d_t = gap_t + c d_{t+1} along a long stream of i.i.d. gaps: its mean is E[gap] / (1 - c).
    gaps = np.random.default_rng(2).exponential(scale=1.0, size=200_000)
    discount, d = 0.9, 0.0
    distances = np.empty_like(gaps)
    for t in range(gaps.size - 1, -1, -1):
        d = gaps[t] + discount * d
        distances[t] = d
    assert distances[:-1000].mean() == pytest.approx(fixed_point_distance(gaps.mean(), discount), rel=0.02)


def test_the_gap_per_coordinate_inverts_the_losss_distance():
    # Eq. 4's L1 spreads the distance over the coordinates.
    assert coordinate_gap(100.0, distance="l1", latent_dim=50) == pytest.approx(2.0)
    # The authors' smooth-L1 per coordinate: its inverse on both branches, continuous at 0.5 (gap 1).
    assert coordinate_gap(0.125, distance="smooth_l1_per_dim") == pytest.approx(0.5)
    assert coordinate_gap(1.5, distance="smooth_l1_per_dim") == pytest.approx(2.0)
    assert coordinate_gap(0.5, distance="smooth_l1_per_dim") == pytest.approx(1.0)
    assert coordinate_gap(0.4999999, distance="smooth_l1_per_dim") == pytest.approx(1.0, abs=1e-6)
    for gap in (0.3, 0.9, 1.7, 40.0):
        value = float(F.smooth_l1_loss(th.tensor(gap), th.tensor(0.0)))  # the loss's smooth-L1 of that gap
        assert coordinate_gap(value, distance="smooth_l1_per_dim") == pytest.approx(gap)
    with pytest.raises(ValueError, match="latent_dim .* got 0"):
        coordinate_gap(1.0, distance="l1", latent_dim=0)


def test_the_layer_norm_gain_of_a_gaussian_pair_gap():
    assert GAUSSIAN_PAIR_GAP == pytest.approx(2 / math.sqrt(math.pi))
    assert layer_norm_gain(GAUSSIAN_PAIR_GAP) == pytest.approx(1.0)
    assert layer_norm_gain(3 * GAUSSIAN_PAIR_GAP) == pytest.approx(3.0)
    samples = np.random.default_rng(3).normal(size=(2, 400_000))
    assert np.abs(samples[0] - samples[1]).mean() == pytest.approx(GAUSSIAN_PAIR_GAP, rel=0.01)
    with pytest.raises(ValueError, match="gap .* got -0.5"):
        layer_norm_gain(-0.5)


def test_random_action_rewards_sum_the_action_repeat_and_repeat_with_the_seed():
    rewards = random_action_rewards("cartpole", "swingup", action_repeat=8, episodes=1, seed=0)
    assert rewards.shape == (125,)  # 1000 physics steps at action repeat 8
    assert np.all(rewards >= 0) and np.all(rewards <= 8)  # dm-control rewards in [0, 1], 8 of them summed
    np.testing.assert_array_equal(rewards, random_action_rewards("cartpole", "swingup", action_repeat=8, episodes=1, seed=0))
    assert not np.array_equal(rewards, random_action_rewards("cartpole", "swingup", action_repeat=8, episodes=1, seed=1))
    with pytest.raises(ValueError, match="episodes .* got 0"):
        random_action_rewards("cartpole", "swingup", action_repeat=8, episodes=0)


def test_the_benchmark_prints_the_scale_each_form_asks_for(capsys):
    bisim_scale = load_benchmark("bisim_scale")
    bisim_scale.main(["--quick", "--action-repeats", "8", "--discounts", "0.5", "0.99"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("action repeat 8: 125 agent steps")
    rows = [line for line in lines if "c=" in line]
    assert len(rows) == 4  # two forms x two discounts
    targets = [float(row.split("target")[1].split()[0]) for row in rows]
    # For one form the target at c = 0.99 is 50 times the one at c = 0.5.
    assert targets[1] == pytest.approx(50 * targets[0], rel=1e-2)  # printed to 2 decimals
    assert "tanh can give it: no" in rows[1]


def test_the_benchmark_refuses_a_task_without_its_domain():
    bisim_scale = load_benchmark("bisim_scale")
    with pytest.raises(SystemExit):
        bisim_scale.parse_args(["--task", "swingup"])


def test_the_latent_scale_chains_the_reward_term_fixed_point_gap_and_gain():
    # Pairs (0, 3), (0.5, 0), (3, 0.5): smooth-L1 gaps 2.5, 0.125, 2.0; L1 gaps 3, 0.5, 2.5.
    scale = metric_scale.latent_scale(np.array([0.0, 0.5, 3.0]), 0.5)
    assert scale["reward_term"] == pytest.approx(4.625 / 3)
    assert scale["target"] == pytest.approx(2 * 4.625 / 3)
    assert scale["gap"] == pytest.approx(2 * 4.625 / 3 + 0.5)
    assert scale["gain"] == pytest.approx((2 * 4.625 / 3 + 0.5) / GAUSSIAN_PAIR_GAP)
    scale = metric_scale.latent_scale(np.array([0.0, 0.5, 3.0]), 0.9, distance="l1", latent_dim=4)
    assert scale["target"] == pytest.approx(20.0) and scale["gap"] == pytest.approx(5.0)
