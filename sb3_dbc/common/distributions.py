"""The actor's tanh-squashed Gaussian with the exact log-determinant of tanh (DrQ's), beside SB3's.

A squashed action is ``a = tanh(u)`` with ``u ~ N(mean, std)``, so ``log p(a) = log N(u) - sum log |da/du|`` with
``log |da/du| = log(1 - tanh(u)^2)``. SB3 (and the SAC-AE / DBC authors' code) computes ``log(1 - a^2 + 1e-6)``,
which stops at ``log(1e-6) = -13.8`` per dimension once the action saturates (and ``a`` rounds to 1 in float32
from ``|u|`` of about 9); DrQ's ``TanhTransform`` computes it exactly as ``2 * (log 2 - u - softplus(-2 u))``,
which keeps falling as ``-2 |u|``. The two agree to ~1e-6 where the action is not saturated.
"""

import math

import torch as th
from stable_baselines3.common.distributions import (
    DiagGaussianDistribution,
    SquashedDiagGaussianDistribution,
    TanhBijector,
)
from torch.nn import functional as F

__all__ = ["SQUASH_LOG_DETS", "ExactSquashedDiagGaussianDistribution", "tanh_log_abs_det"]

#: The log-determinants of the tanh squashing: ``"epsilon"`` (SB3's and the DBC authors') or ``"exact"`` (DrQ's).
SQUASH_LOG_DETS = ("epsilon", "exact")


def tanh_log_abs_det(gaussian_actions: th.Tensor) -> th.Tensor:
    """``log |d tanh(u) / du| = log(1 - tanh(u)^2)`` elementwise, in the form that stays exact for large ``|u|``:
    ``2 * (log 2 - u - softplus(-2 u))``.

    :param gaussian_actions: the actions before the squashing, ``u``
    :return: the log-determinant of each element
    """
    return 2.0 * (math.log(2.0) - gaussian_actions - F.softplus(-2.0 * gaussian_actions))


class ExactSquashedDiagGaussianDistribution(SquashedDiagGaussianDistribution):
    """SB3's :class:`~stable_baselines3.common.distributions.SquashedDiagGaussianDistribution` with the exact
    log-determinant of :func:`tanh_log_abs_det` in place of ``log(1 - a^2 + epsilon)``. Sampling, the mode and the
    parameters are SB3's.

    :param action_dim: dimension of the action space
    """

    def log_prob(self, actions: th.Tensor, gaussian_actions: th.Tensor | None = None) -> th.Tensor:
        if gaussian_actions is None:
            # Only the squashed actions (e.g. from the replay buffer): invert them as SB3 does, clipped inside (-1, 1).
            gaussian_actions = TanhBijector.inverse(actions)
        log_prob = DiagGaussianDistribution.log_prob(self, gaussian_actions)
        return log_prob - tanh_log_abs_det(gaussian_actions).sum(dim=1)
