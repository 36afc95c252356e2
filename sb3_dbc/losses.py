"""Loss functions of Deep Bisimulation for Control (Zhang et al., ICLR 2021), as pure tensor functions.

No state, no logger, no module: every function maps tensors with a leading batch dimension ``B`` to a
tensor. ``Z`` is the latent size. ``sigma`` always means standard deviations (not variances).

The bisimulation objective (paper, Eq. 4) asks the latent L1 distance of two states to match their
on-policy bisimulation distance::

    J(phi) = ( ||z_i - z_j||_1 - |r_i - r_j| - gamma * W2(P(.|zbar_i, a_i), P(.|zbar_j, a_j)) )^2

where ``P`` is a diagonal-Gaussian latent dynamics model and ``W2`` has the closed form
``W2^2 = ||mu_i - mu_j||_2^2 + ||sigma_i - sigma_j||_2^2``.
"""

import torch as th
from torch.nn import functional as F

__all__ = [
    "DBC_LOSS_FORMS",
    "batch_discount",
    "bisimulation_loss",
    "gaussian_w2",
    "gaussian_w2_per_dim",
    "reward_loss",
    "safe_sqrt",
    "transition_loss",
]

#: The two forms of DBC's loss that :func:`bisimulation_loss` computes (its ``distance`` argument). The distances
#: ``DBCSAC(bisim_distance=...)`` accepts are the table :data:`sb3_dbc.objectives.distances.BISIM_DISTANCES`.
DBC_LOSS_FORMS = ("l1", "smooth_l1_per_dim")


def safe_sqrt(x: th.Tensor) -> th.Tensor:
    """Exact square root of a non-negative tensor whose gradient is 0 (not inf/NaN) where ``x == 0``.

    A pair compared with itself (a permutation can map ``i`` to ``i``) has a zero W2 distance; plain
    ``th.sqrt`` would give an infinite derivative there. The inner ``where`` keeps the masked branch
    finite, so no NaN leaks into the backward pass.
    """
    positive = x > 0
    return th.where(positive, th.sqrt(th.where(positive, x, th.ones_like(x))), th.zeros_like(x))


def check_pairs(name: str, a: th.Tensor, b: th.Tensor, ndim: int = 2) -> None:
    """Raise a ValueError, naming ``name`` and the shapes, unless ``a`` and ``b`` are paired ``(batch, latent)`` tensors."""
    if a.shape != b.shape:
        raise ValueError(f"{name}: the two sides must have the same shape, got {tuple(a.shape)} and {tuple(b.shape)}")
    if a.ndim != ndim:
        raise ValueError(f"{name}: expected a tensor of shape (batch, latent), got shape {tuple(a.shape)}")


def gaussian_w2_per_dim(mu_i: th.Tensor, sigma_i: th.Tensor, mu_j: th.Tensor, sigma_j: th.Tensor) -> th.Tensor:
    """W2 distance of each coordinate's 1-D Gaussians: ``sqrt((mu_i - mu_j)^2 + (sigma_i - sigma_j)^2)``.

    This is what the authors' code uses in its bisimulation target (one W2 per latent coordinate).

    :param mu_i: means, shape (B, Z)
    :param sigma_i: standard deviations, shape (B, Z)
    :param mu_j: means of the other side, shape (B, Z)
    :param sigma_j: standard deviations of the other side, shape (B, Z)
    :return: shape (B, Z), finite with a finite gradient when a pair is identical
    """
    check_pairs("gaussian_w2_per_dim(mu)", mu_i, mu_j)
    check_pairs("gaussian_w2_per_dim(sigma)", sigma_i, sigma_j)
    if mu_i.shape != sigma_i.shape:
        raise ValueError(f"gaussian_w2_per_dim: mu {tuple(mu_i.shape)} and sigma {tuple(sigma_i.shape)} shapes differ")
    return safe_sqrt((mu_i - mu_j).pow(2) + (sigma_i - sigma_j).pow(2))


def gaussian_w2(mu_i: th.Tensor, sigma_i: th.Tensor, mu_j: th.Tensor, sigma_j: th.Tensor) -> th.Tensor:
    """2-Wasserstein distance (not squared) between diagonal Gaussians ``N(mu_i, diag(sigma_i^2))`` and
    ``N(mu_j, diag(sigma_j^2))``, in closed form::

        W2 = sqrt( ||mu_i - mu_j||_2^2 + ||sigma_i - sigma_j||_2^2 )

    :param mu_i: means, shape (B, Z)
    :param sigma_i: standard deviations, shape (B, Z)
    :param mu_j: means of the other side, shape (B, Z)
    :param sigma_j: standard deviations of the other side, shape (B, Z)
    :return: shape (B,), finite with a finite gradient when a pair is identical
    """
    check_pairs("gaussian_w2(mu)", mu_i, mu_j)
    check_pairs("gaussian_w2(sigma)", sigma_i, sigma_j)
    if mu_i.shape != sigma_i.shape:
        raise ValueError(f"gaussian_w2: mu {tuple(mu_i.shape)} and sigma {tuple(sigma_i.shape)} shapes differ")
    return safe_sqrt(((mu_i - mu_j).pow(2) + (sigma_i - sigma_j).pow(2)).sum(dim=-1))


def batch_discount(discount: float | th.Tensor, like: th.Tensor) -> th.Tensor:
    """
    :param discount: a float, or a tensor of shape (B,) or (B, 1) (per-transition discounts, e.g. ``gamma * (1 - done)``)
    :param like: a (B, ...) tensor whose dtype, device and batch size the result takes
    :return: a scalar tensor, or shape (B,) to broadcast against per-pair distances
    """
    discount = th.as_tensor(discount, dtype=like.dtype, device=like.device)
    return discount.reshape(like.shape[0]) if discount.ndim > 0 else discount


def bisimulation_loss(
    z_i: th.Tensor,
    z_j: th.Tensor,
    r_i: th.Tensor,
    r_j: th.Tensor,
    mu_i: th.Tensor,
    sigma_i: th.Tensor,
    mu_j: th.Tensor,
    sigma_j: th.Tensor,
    discount: float | th.Tensor,
    distance: str = "l1",
) -> th.Tensor:
    """Mean squared gap between latent distances and bisimulation distances over the pairs ``(i, j)``.

    ``distance="l1"`` is the paper's Eq. (4), one scalar per pair::

        d_ij = ||z_i - z_j||_1 - |r_i - r_j| - discount * W2(N(mu_i, sigma_i), N(mu_j, sigma_j))
        loss = mean_pairs d_ij^2

    ``distance="smooth_l1_per_dim"`` is what the authors' code computes: coordinate by coordinate, with
    smooth-L1 (Huber, beta = 1) for the latent and reward gaps (the reward gap is broadcast to every
    coordinate) and a per-coordinate W2::

        d_ijk = smoothL1(z_ik, z_jk) - smoothL1(r_i, r_j) - discount * sqrt((mu_ik - mu_jk)^2 + (sigma_ik - sigma_jk)^2)
        loss = mean_{pairs, k} d_ijk^2

    Gradients flow through ``z_i`` and ``z_j`` only as far as the caller lets them: the paper stops the
    gradient through the dynamics prediction (pass detached ``mu`` and ``sigma``).

    :param z_i: latents, shape (B, Z)
    :param z_j: latents of the paired states, shape (B, Z)
    :param r_i: rewards, shape (B,) or (B, 1)
    :param r_j: rewards of the paired states, shape (B,) or (B, 1)
    :param mu_i: predicted next-latent means, shape (B, Z')
    :param sigma_i: predicted next-latent standard deviations, shape (B, Z')
    :param mu_j: predicted next-latent means of the paired states, shape (B, Z')
    :param sigma_j: predicted next-latent standard deviations of the paired states, shape (B, Z')
        (``Z' == Z`` for ``"smooth_l1_per_dim"``)
    :param discount: the bisimulation discount, a float or a tensor of shape (B,) or (B, 1)
    :param distance: ``"l1"`` (paper) or ``"smooth_l1_per_dim"`` (authors' code)
    :return: scalar tensor
    """
    if distance not in DBC_LOSS_FORMS:
        raise ValueError(f"Unknown bisimulation distance {distance!r}; accepted: {', '.join(DBC_LOSS_FORMS)}")
    check_pairs("bisimulation_loss(z)", z_i, z_j)
    batch_size = z_i.shape[0]
    if r_i.shape != r_j.shape or r_i.numel() != batch_size:
        raise ValueError(
            f"bisimulation_loss: rewards must have shape (B,) or (B, 1) with B={batch_size}, "
            f"got {tuple(r_i.shape)} and {tuple(r_j.shape)}"
        )
    if mu_i.shape[0] != batch_size:
        raise ValueError(f"bisimulation_loss: mu has batch size {mu_i.shape[0]}, the latents {batch_size}")
    r_i, r_j = r_i.reshape(batch_size), r_j.reshape(batch_size)
    discount = batch_discount(discount, z_i)

    if distance == "l1":
        z_dist = (z_i - z_j).abs().sum(dim=-1)
        r_dist = (r_i - r_j).abs()
        transition_dist = gaussian_w2(mu_i, sigma_i, mu_j, sigma_j)
        return (z_dist - r_dist - discount * transition_dist).pow(2).mean()

    if mu_i.shape != z_i.shape:
        raise ValueError(
            f"bisimulation_loss(distance='smooth_l1_per_dim'): the dynamics prediction {tuple(mu_i.shape)} "
            f"must have the latent's shape {tuple(z_i.shape)}"
        )
    z_dist = F.smooth_l1_loss(z_i, z_j, reduction="none")  # (B, Z)
    r_dist = F.smooth_l1_loss(r_i, r_j, reduction="none").unsqueeze(-1)  # (B, 1), broadcast over Z
    transition_dist = gaussian_w2_per_dim(mu_i, sigma_i, mu_j, sigma_j)  # (B, Z)
    if discount.ndim > 0:
        discount = discount.unsqueeze(-1)
    return (z_dist - r_dist - discount * transition_dist).pow(2).mean()


def transition_loss(mu: th.Tensor, sigma: th.Tensor, next_z: th.Tensor) -> th.Tensor:
    """Gaussian negative log-likelihood of the observed next latent, without the constant::

        mean( 0.5 * ((mu - next_z) / sigma)^2 + log(sigma) )

    ``next_z`` should be detached (a regression target); the gradient reaches the encoder through the
    latent fed to the dynamics model. A deterministic model passes ``sigma = 1`` (half the MSE).

    :param mu: predicted means, shape (B, Z) or (E, B, Z) for an ensemble of E members
    :param sigma: predicted standard deviations, same shape as ``mu``
    :param next_z: observed next latents, shape (B, Z) (broadcast over ensemble members)
    :return: scalar tensor, the mean over members, batch and coordinates
    """
    if mu.shape != sigma.shape:
        raise ValueError(f"transition_loss: mu {tuple(mu.shape)} and sigma {tuple(sigma.shape)} shapes differ")
    if mu.shape[-2:] != next_z.shape:
        raise ValueError(f"transition_loss: prediction {tuple(mu.shape)} does not match next latent {tuple(next_z.shape)}")
    return (0.5 * ((mu - next_z) / sigma).pow(2) + th.log(sigma)).mean()


def reward_loss(predicted_reward: th.Tensor, reward: th.Tensor) -> th.Tensor:
    """Mean squared error of the reward decoder.

    :param predicted_reward: shape (B, 1) or (B,)
    :param reward: shape (B, 1) or (B,)
    :return: scalar tensor
    """
    if predicted_reward.numel() != reward.numel():
        raise ValueError(
            f"reward_loss: prediction {tuple(predicted_reward.shape)} and reward {tuple(reward.shape)} sizes differ"
        )
    return F.mse_loss(predicted_reward.reshape(-1), reward.reshape(-1))
