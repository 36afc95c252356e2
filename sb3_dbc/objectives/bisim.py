"""DBC's auxiliary objective: latent dynamics + reward decoder + bisimulation loss."""

import torch as th
from gymnasium import spaces

from sb3_dbc.common.torch_layers import RewardDecoder, make_transition_model
from sb3_dbc.losses import BISIM_DISTANCES, bisimulation_loss, reward_loss, transition_loss
from sb3_dbc.objectives.base import AuxiliaryObjective, LatentBatch


class BisimulationObjective(AuxiliaryObjective):
    """``bisim_coef * J(phi) + transition NLL + reward MSE`` on one batch (the losses the authors sum and
    backpropagate once per update).

    - Transition: ``P(z, a)`` predicts the next latent; Gaussian NLL against ``next_z`` (detached). The gradient
      reaches the encoder through the input ``z``.
    - Reward: the decoder reads a reparameterised sample of the predicted next latent; MSE against the reward.
    - Bisimulation (paper, Eq. 4): pairs are the batch and a random permutation of it; the dynamics prediction in
      the target uses the stop-gradient latent ``zbar`` (here: the same forward pass, detached, which has the same
      values). With an ensemble, the loss is averaged over members.

    :param latent_dim: size Z of the latent
    :param action_space: the (Box) action space
    :param transition_model: ``"probabilistic"``, ``"deterministic"`` or ``"ensemble"``
    :param ensemble_size: members of the ensemble (``transition_model="ensemble"`` only)
    :param bisim_distance: ``"smooth_l1_per_dim"`` (authors' code) or ``"l1"`` (paper, Eq. 4); see
        :func:`sb3_dbc.losses.bisimulation_loss`
    :param bisim_coef: weight of the bisimulation loss
    :param discount: the bisimulation discount (DBCSAC passes ``gamma``)
    :param hidden_dim: hidden width of the dynamics model and reward decoder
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
    ) -> None:
        super().__init__(latent_dim, action_space)
        if bisim_distance not in BISIM_DISTANCES:
            raise ValueError(f"Unknown bisim_distance {bisim_distance!r}; accepted: {', '.join(BISIM_DISTANCES)}")
        if bisim_coef < 0:
            raise ValueError(f"bisim_coef must be >= 0, got {bisim_coef}")
        self.bisim_distance = bisim_distance
        self.bisim_coef = float(bisim_coef)
        self.discount = float(discount)
        self.transition_model = make_transition_model(transition_model, latent_dim, self.action_dim, ensemble_size, hidden_dim)
        self.reward_decoder = RewardDecoder(latent_dim, hidden_dim)

    def forward(self, batch: LatentBatch) -> dict[str, th.Tensor]:
        mu, sigma, transition, reward = self._dynamics_losses(batch)
        bisim, metrics = self._bisimulation_term(batch, mu, sigma)
        loss = self.bisim_coef * bisim + transition + reward
        return {
            "loss": loss,
            "bisim_loss": bisim.detach(),
            "transition_loss": transition.detach(),
            "reward_loss": reward.detach(),
            **metrics,
        }

    def _dynamics_losses(self, batch: LatentBatch) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """The dynamics prediction ``(mu, sigma)`` (``(B, Z)``, or ``(E, B, Z)`` for an ensemble; one forward serves
        every term) and the transition and reward losses."""
        mu, sigma = self.transition_model(batch.z, batch.actions)
        transition = transition_loss(mu, sigma, batch.next_z)
        reward = reward_loss(self.reward_decoder(self.transition_model.sample(mu, sigma)), batch.rewards)
        return mu, sigma, transition, reward

    def _bisimulation_term(
        self, batch: LatentBatch, mu: th.Tensor, sigma: th.Tensor
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """``J`` over the pairs (i, perm(i)) and extra metrics to log (none here)."""
        perm = th.randperm(batch.z.shape[0], device=batch.z.device)
        # The dynamics target carries no gradient (zbar in Eq. 4).
        return self._dbc_bisimulation(batch.z, batch.rewards, mu.detach(), sigma.detach(), perm), {}

    def _dbc_bisimulation(
        self, z: th.Tensor, rewards: th.Tensor, mu_bar: th.Tensor, sigma_bar: th.Tensor, perm: th.Tensor
    ) -> th.Tensor:
        """DBC's loss with the (detached) dynamics prediction in the W2 target, averaged over ensemble members."""
        if mu_bar.ndim == 2:
            mu_bar, sigma_bar = mu_bar.unsqueeze(0), sigma_bar.unsqueeze(0)
        return th.stack(
            [
                bisimulation_loss(
                    z, z[perm], rewards, rewards[perm], m, s, m[perm], s[perm], self.discount, self.bisim_distance
                )
                for m, s in zip(mu_bar, sigma_bar, strict=True)
            ]
        ).mean()
