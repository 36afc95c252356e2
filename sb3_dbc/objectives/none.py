"""No auxiliary objective: the encoder learns from the critic's TD loss alone (the paper's "SAC" baseline)."""

import torch as th
from gymnasium import spaces

from sb3_dbc.objectives.base import AuxiliaryObjective, LatentBatch


class NoAuxiliaryObjective(AuxiliaryObjective):
    """An objective with no parameters and a constant zero loss.

    The returned loss carries no gradient (``loss.requires_grad`` is False): the algorithm then skips the auxiliary
    backward pass and the encoder/dynamics optimizer steps entirely, so the encoder is trained by the critic only
    and an update costs what a plain SAC update with this encoder costs.

    :param latent_dim: size Z of the encoder latent
    :param action_space: the (Box) action space
    :param observation_space: the observation space (unused)
    """

    trains_encoder = False

    def __init__(self, latent_dim: int, action_space: spaces.Box, observation_space: spaces.Space | None = None) -> None:
        super().__init__(latent_dim, action_space, observation_space)

    def forward(self, batch: LatentBatch) -> dict[str, th.Tensor]:
        return {"loss": batch.z.new_zeros(())}
