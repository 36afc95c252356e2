"""sb3_dbc.common.distributions: the exact log-determinant of the actor's tanh squashing (DrQ's) beside SB3's."""

import math

import pytest
import torch as th
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution

from sb3_dbc.common.distributions import ExactSquashedDiagGaussianDistribution, tanh_log_abs_det


def test_tanh_log_abs_det_is_log_one_minus_tanh_squared_also_where_tanh_saturates():
    u = th.tensor([0.0, 0.5, -3.0, 12.0, -30.0], dtype=th.float64)
    # By hand: d tanh(u)/du = 1 / cosh(u)^2, so the log-determinant is -2 log cosh(u).
    expected = [0.0, -2 * math.log(math.cosh(0.5)), -2 * math.log(math.cosh(3.0)), -2 * math.log(math.cosh(12.0))]
    expected.append(-2 * (30.0 - math.log(2.0)))  # cosh(30) = e^30 (1 + e^-60) / 2
    assert tanh_log_abs_det(u).tolist() == pytest.approx(expected, rel=1e-12)
    # In float32 too: tanh(12) rounds to 1, the exact form does not need it.
    assert float(tanh_log_abs_det(th.tensor(12.0))) == pytest.approx(-2 * (12.0 - math.log(2.0)), rel=1e-6)


def _log_probs(gaussian_actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    mean, log_std = th.zeros_like(gaussian_actions), th.zeros_like(gaussian_actions)
    epsilon, exact = SquashedDiagGaussianDistribution(2), ExactSquashedDiagGaussianDistribution(2)
    epsilon.proba_distribution(mean, log_std)
    exact.proba_distribution(mean, log_std)
    actions = th.tanh(gaussian_actions)
    return epsilon.log_prob(actions, gaussian_actions), exact.log_prob(actions, gaussian_actions)


def test_exact_log_prob_by_hand_and_against_sb3s_where_the_action_is_not_saturated():
    u = th.tensor([[0.5, -1.0]], dtype=th.float64)
    # N(0, 1) log-density of each u, minus -2 log cosh(u) of each.
    by_hand = sum(-0.5 * x * x - 0.5 * math.log(2 * math.pi) + 2 * math.log(math.cosh(x)) for x in (0.5, -1.0))
    sb3, exact = _log_probs(u)
    assert float(exact) == pytest.approx(by_hand, rel=1e-12)
    assert float(sb3) == pytest.approx(by_hand, abs=1e-5)  # SB3's 1e-6 moves it by ~1e-6 / (1 - a^2)


def test_exact_log_prob_keeps_falling_where_sb3s_stops_at_log_epsilon():
    u = th.tensor([[12.0, 0.0]])
    sb3, exact = _log_probs(u)
    gaussian = -0.5 * 144.0 - math.log(2 * math.pi)
    assert float(sb3) == pytest.approx(gaussian - math.log(1e-6), rel=1e-5)  # tanh(12) is 1.0 in float32
    assert float(exact) == pytest.approx(gaussian + 2 * (12.0 - math.log(2.0)), rel=1e-5)


def test_squashed_actions_alone_are_inverted_as_sb3_does():
    u = th.tensor([[0.3, -0.7]])
    distribution = ExactSquashedDiagGaussianDistribution(2).proba_distribution(th.zeros(1, 2), th.zeros(1, 2))
    assert float(distribution.log_prob(th.tanh(u))) == pytest.approx(float(distribution.log_prob(th.tanh(u), u)), rel=1e-5)
