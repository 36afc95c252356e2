"""DBC's objective with later bisimulation distances (MICo, SimSR) and the robust-DBC guards.

See :mod:`sb3_dbc.objectives.distances` for the distances and the papers.
"""

import torch as th
from gymnasium import spaces

from sb3_dbc.losses import BISIM_DISTANCES
from sb3_dbc.objectives.base import LatentBatch
from sb3_dbc.objectives.bisim import BisimulationObjective
from sb3_dbc.objectives.distances import max_norm_project, mico_loss, prediction_error, simsr_loss

#: DBC's distances (a learned W2 dynamics target) and the sampled-next-state variants.
VARIANT_DISTANCES = (*BISIM_DISTANCES, "mico", "simsr")


class BisimulationVariantObjective(BisimulationObjective):
    """``bisim_coef * J + transition NLL + reward MSE``, as :class:`BisimulationObjective`, with a choice of ``J``
    and two optional guards. The dynamics model and reward decoder are trained exactly as in DBC in every case.

    ``J`` by ``bisim_distance`` (pairs: the batch and a random permutation of it, as DBC):

    - ``"l1"`` / ``"smooth_l1_per_dim"``: DBC's loss (:func:`sb3_dbc.losses.bisimulation_loss`), the dynamics
      prediction (detached) in the W2 target;
    - ``"mico"``: :func:`~sb3_dbc.objectives.distances.mico_loss`, ``U(z_i, z_j)`` towards
      ``|r_i - r_j| + gamma * U(zbar'_i, zbar'_j)`` with ``zbar'`` the target encoder's latents of the sampled next
      observations (no dynamics model in the target);
    - ``"simsr"``: :func:`~sb3_dbc.objectives.distances.simsr_loss`, ``1 - cos(z_i, z_j)`` towards
      ``simsr_reward_scale * |r_i - r_j| + gamma * (1 - cos(zbar'_i, zbar'_j))``. SimSR's own code L2-normalises the
      encoder output (instead of LayerNorm) and takes the next latents from its dynamics ensemble; here the cosine
      normalises inside the distance and the next latents are the sampled ones, as for MICo.

    Guards (robust DBC, Kemertas & Aumentado-Armstrong 2021):

    - ``latent_max_norm``: project the latents that enter ``J`` (``z``, and the next latents or predicted means of
      the target) onto the ball of that radius (:func:`~sb3_dbc.objectives.distances.max_norm_project`; L1 ball for
      the L1 distances, L2 for MICo). Robust DBC constrains the representation itself (the critic sees the
      projection too); here only the bisimulation term does. Refused with ``"simsr"`` (the cosine distance ignores norms).
    - ``intrinsic_reward_coef``: add ``coef * mean_k (mu_k - next_z_k)^2`` (the dynamics model's prediction error,
      detached) to the rewards of the bisimulation target, so states still differ where the reward is flat. Robust
      DBC proposes it as an intrinsic reward; here only the bisimulation target sees it, the critic's rewards are
      the environment's.

    Logged: ``bisim_loss``, ``transition_loss``, ``reward_loss`` and, with ``intrinsic_reward_coef > 0``,
    ``intrinsic_reward`` (its batch mean before the coefficient).

    :param latent_dim: size Z of the latent
    :param action_space: the (Box) action space
    :param transition_model: ``"probabilistic"``, ``"deterministic"`` or ``"ensemble"``
    :param ensemble_size: members of the ensemble
    :param bisim_distance: one of :data:`VARIANT_DISTANCES`
    :param bisim_coef: weight of ``J``
    :param discount: the bisimulation discount
    :param hidden_dim: hidden width of the dynamics model and reward decoder
    :param mico_beta: weight of MICo's angular term
    :param simsr_reward_scale: SimSR's reward-gap scale
    :param latent_max_norm: radius of the max-norm projection, or ``None`` (off)
    :param intrinsic_reward_coef: weight of the intrinsic reward in the bisimulation target (0: off)
    """

    def __init__(
        self,
        latent_dim: int,
        action_space: spaces.Box,
        transition_model: str = "probabilistic",
        ensemble_size: int = 5,
        bisim_distance: str = "smooth_l1_per_dim",
        bisim_coef: float = 0.5,
        discount: float = 0.99,
        hidden_dim: int = 512,
        mico_beta: float = 0.1,
        simsr_reward_scale: float = 1.0,
        latent_max_norm: float | None = None,
        intrinsic_reward_coef: float = 0.0,
    ) -> None:
        check_variant_arguments(bisim_distance, mico_beta, simsr_reward_scale, latent_max_norm, intrinsic_reward_coef)
        # The parent builds the dynamics model and reward decoder; its own distance check knows DBC's two only.
        dbc_distance = bisim_distance if bisim_distance in BISIM_DISTANCES else "l1"
        super().__init__(
            latent_dim, action_space, transition_model, ensemble_size, dbc_distance, bisim_coef, discount, hidden_dim
        )
        self.bisim_distance = bisim_distance
        self.mico_beta = float(mico_beta)
        self.simsr_reward_scale = float(simsr_reward_scale)
        self.latent_max_norm = None if latent_max_norm is None else float(latent_max_norm)
        self.intrinsic_reward_coef = float(intrinsic_reward_coef)

    def _project(self, z: th.Tensor) -> th.Tensor:
        if self.latent_max_norm is None:
            return z
        return max_norm_project(z, self.latent_max_norm, ord=2 if self.bisim_distance == "mico" else 1)

    def _bisimulation_term(
        self, batch: LatentBatch, mu: th.Tensor, sigma: th.Tensor
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        rewards = batch.rewards
        metrics: dict[str, th.Tensor] = {}
        if self.intrinsic_reward_coef > 0:
            intrinsic = prediction_error(mu.detach(), batch.next_z).reshape(rewards.shape)
            rewards = rewards + self.intrinsic_reward_coef * intrinsic
            metrics["intrinsic_reward"] = intrinsic.mean()

        perm = th.randperm(batch.z.shape[0], device=batch.z.device)
        z = self._project(batch.z)
        if self.bisim_distance in ("mico", "simsr"):
            next_z = self._project(batch.target_next_z.detach())
            pair_loss = mico_loss if self.bisim_distance == "mico" else simsr_loss
            scale = self.mico_beta if self.bisim_distance == "mico" else self.simsr_reward_scale
            return pair_loss(z, z[perm], rewards, rewards[perm], next_z, next_z[perm], self.discount, scale), metrics
        # zbar: no gradient through the target
        return self._dbc_bisimulation(z, rewards, self._project(mu.detach()), sigma.detach(), perm), metrics


def check_variant_arguments(
    bisim_distance: str,
    mico_beta: float,
    simsr_reward_scale: float,
    latent_max_norm: float | None,
    intrinsic_reward_coef: float,
) -> None:
    """Reject bad or contradictory variant options (each named, with what is accepted).

    :raises ValueError: on an unknown distance, a negative weight, a non-positive ``latent_max_norm``, an option of
        another distance set away from its default (``mico_beta`` without ``"mico"``, ``simsr_reward_scale``
        without ``"simsr"``), or ``latent_max_norm`` with ``"simsr"`` (the cosine distance ignores norms)
    """
    if bisim_distance not in VARIANT_DISTANCES:
        raise ValueError(f"Unknown bisim_distance {bisim_distance!r}; accepted: {', '.join(VARIANT_DISTANCES)}")
    for name, value in (
        ("mico_beta", mico_beta),
        ("simsr_reward_scale", simsr_reward_scale),
        ("intrinsic_reward_coef", intrinsic_reward_coef),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    # Options of one distance are refused with another instead of being ignored (the defaults are always accepted).
    if bisim_distance != "mico" and mico_beta != 0.1:
        raise ValueError(f"mico_beta is used only with bisim_distance='mico', got bisim_distance={bisim_distance!r}")
    if bisim_distance != "simsr" and simsr_reward_scale != 1.0:
        raise ValueError(f"simsr_reward_scale is used only with bisim_distance='simsr', got bisim_distance={bisim_distance!r}")
    if latent_max_norm is not None:
        if isinstance(latent_max_norm, bool) or not isinstance(latent_max_norm, (int, float)) or not latent_max_norm > 0:
            raise ValueError(f"latent_max_norm must be None (off) or a number > 0, got {latent_max_norm!r}")
        if bisim_distance == "simsr":
            raise ValueError("latent_max_norm has no effect with bisim_distance='simsr' (the cosine distance ignores norms)")
