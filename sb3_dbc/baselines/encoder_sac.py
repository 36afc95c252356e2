"""EncoderSAC: the DBC paper's "SAC" baseline, DBC's agent with no auxiliary objective."""

from sb3_dbc.objective_sac import ObjectiveSAC
from sb3_dbc.objectives import NoAuxiliaryObjective


class EncoderSAC(ObjectiveSAC):
    """The paper's "SAC" baseline: DBC's agent with no auxiliary loss; the encoder is trained by the critic alone.

    Same encoder, actor/critic routing (the actor reads detached conv features), optimizers and schedule as
    :class:`~sb3_dbc.DBCSAC`, with :class:`~sb3_dbc.objectives.NoAuxiliaryObjective`: each update is one critic step
    (and the actor and target steps). Unlike SB3's SAC with ``PixelEncoder``, the actor and critic share one conv
    trunk. ``update_order="fused"`` (default) skips all auxiliary work; ``"sequential"`` still re-encodes the batch
    after the critic step for the actor, as DBC's sequential order does. The encoder and objective optimizer
    arguments (``encoder_lr``, ``dynamics_*``...) are refused: nothing would use them.

    Logged: the SAC keys (``critic_loss``, ``actor_loss``, ``ent_coef``, ``ent_coef_loss``, ``latent_norm``).

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a policy class
    :param env: the environment
    :param args: :class:`~sb3_dbc.ObjectiveSAC`'s positional arguments after ``env``
    :param kwargs: :class:`~sb3_dbc.ObjectiveSAC`'s keyword arguments
    """

    objective_class = NoAuxiliaryObjective
