"""The DBC paper's comparison methods on DBCSAC's scaffold: the same SAC, encoder, optimizers and schedule, each with
its own auxiliary objective (a module of :mod:`sb3_dbc.objectives`).

- ``EncoderSAC``: no auxiliary objective (:class:`~sb3_dbc.objectives.NoAuxiliaryObjective`); the critic's TD loss
  trains the encoder.
- ``ReconstructionSAC``: :class:`~sb3_dbc.objectives.ReconstructionObjective` (``reconstruction_coef``,
  ``latent_l2_coef``, ``image_offset``).
- ``ContrastiveSAC``: :class:`~sb3_dbc.objectives.ContrastiveObjective` (``contrastive_coef``, ``temperature``,
  ``contrastive_keys``).
- ``DeepMDPSAC``: :class:`~sb3_dbc.objectives.DeepMDPObjective` (``reward_input``; DBCSAC's ``transition_model`` and
  ``ensemble_size``).
- ``CastroBisimSAC``: :class:`~sb3_dbc.objectives.CastroBisimObjective` (``psi_hidden``, ``psi_tau``, ``psi_pairs``,
  ``psi_coef``).

Every class is a thin :class:`~sb3_dbc.DBCSAC` subclass: it only overrides ``_aux_objective_spec()``. Its own
arguments are keyword-only; every other argument is DBCSAC's (same meaning, same defaults), except the DBC
arguments a method has no use for (the bisimulation ones: ``bisim_coef``, ``bisim_distance``, ``mico_beta``,
``simsr_reward_scale``, ``latent_max_norm``, ``intrinsic_reward_coef``; ``transition_model`` / ``ensemble_size``
outside DeepMDP; also the encoder/dynamics optimizer settings for ``EncoderSAC``, which has neither an auxiliary
gradient nor auxiliary parameters), which raise a ``TypeError`` instead of being ignored.
The objective's parameters are trained by DBCSAC's "dynamics" optimizer (``dynamics_lr``, ``dynamics_betas``,
``dynamics_weight_decay``: the reconstruction decoder's weight decay is ``dynamics_weight_decay``, 1e-7 by
default, the paper's decoder weight decay); its loss's gradient on the latent is stepped by the encoder optimizer.
Saving and loading work as for DBCSAC (the objective is part of the policy's state dict).

The later bisimulation variants (MICo, SimSR, the robust-DBC guards) are options of :class:`~sb3_dbc.DBCSAC`
itself (``bisim_distance``, ``mico_beta``, ``simsr_reward_scale``, ``latent_max_norm``, ``intrinsic_reward_coef``).
"""

import inspect
from typing import Any, ClassVar, NoReturn, TypeVar

from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_dbc.dbc import DBCSAC
from sb3_dbc.dbc.policies import DBCPolicy
from sb3_dbc.objectives import (
    CastroBisimObjective,
    ContrastiveObjective,
    DeepMDPObjective,
    NoAuxiliaryObjective,
    ReconstructionObjective,
)
from sb3_dbc.objectives.castro import CASTRO_PAIRS
from sb3_dbc.objectives.contrastive import CONTRASTIVE_KEYS
from sb3_dbc.objectives.deepmdp import REWARD_INPUTS

SelfObjectiveSAC = TypeVar("SelfObjectiveSAC", bound="ObjectiveSAC")

#: DBCSAC arguments that only the bisimulation objective (and its variants) reads.
_BISIM_ONLY = (
    "bisim_coef",
    "bisim_distance",
    "mico_beta",
    "simsr_reward_scale",
    "latent_max_norm",
    "intrinsic_reward_coef",
)
_DYNAMICS_MODEL = ("transition_model", "ensemble_size")
_AUX_OPTIMIZERS = ("encoder_lr", "encoder_betas", "dynamics_lr", "dynamics_betas", "dynamics_weight_decay")


def _check_non_negative(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"Unknown {name} {value!r}; accepted: {', '.join(choices)}")


class ObjectiveSAC(DBCSAC):
    """Base of the comparison methods: DBCSAC whose auxiliary objective is chosen by the subclass.

    Adds to DBCSAC: arguments a subclass does not use are refused (``unused_arguments``); the tensorboard run is
    named after the class. (DBCSAC itself skips the auxiliary step of a loss without gradient and calls the
    objective's ``update_targets()`` with its own target updates.)

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a :class:`~sb3_dbc.dbc.DBCPolicy` class
    :param env: the environment (Box actions)
    :param args: DBCSAC's positional arguments after ``env``
    :param kwargs: DBCSAC's keyword arguments
    """

    #: DBCSAC arguments this method has no use for (passing one raises a TypeError).
    unused_arguments: ClassVar[tuple[str, ...]] = _BISIM_ONLY + _DYNAMICS_MODEL

    def __init__(self, policy: str | type[DBCPolicy], env: GymEnv | str, *args: Any, **kwargs: Any) -> None:
        unused = sorted(set(self.unused_arguments) & set(kwargs))
        if unused:
            raise TypeError(
                f"{type(self).__name__} does not use {', '.join(unused)} (they configure an objective it does not "
                f"train); remove them. Its own arguments: {', '.join(self._own_arguments()) or 'none'}"
            )
        super().__init__(policy, env, *args, **kwargs)

    @classmethod
    def _own_arguments(cls) -> list[str]:
        """The keyword-only arguments of this class's constructor (its objective's settings)."""
        return [
            name
            for name, parameter in inspect.signature(cls.__init__).parameters.items()
            if parameter.kind is inspect.Parameter.KEYWORD_ONLY
        ]

    def learn(
        self: SelfObjectiveSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfObjectiveSAC:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )


class EncoderSAC(ObjectiveSAC):
    """The paper's "SAC" baseline: DBC's agent with no auxiliary loss; the encoder is trained by the critic alone.

    Same encoder, actor/critic routing (the actor reads detached conv features), optimizers and schedule as
    DBCSAC, with :class:`~sb3_dbc.objectives.NoAuxiliaryObjective`: each update is one critic step (and the actor and
    target steps). Unlike SB3's SAC with ``DBCEncoder``, the actor and critic share one conv trunk.
    ``update_order="fused"`` (default) skips all auxiliary work; ``"sequential"`` still re-encodes the batch after
    the critic step for the actor, as DBCSAC's sequential order does.

    Logged: DBCSAC's SAC keys (``critic_loss``, ``actor_loss``, ``ent_coef``, ``ent_coef_loss``, ``latent_norm``).

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a policy class
    :param env: the environment
    :param args: DBCSAC's positional arguments after ``env``
    :param kwargs: DBCSAC's keyword arguments, except the bisimulation, dynamics-model, encoder-optimizer and
        dynamics-optimizer ones
    """

    unused_arguments = _BISIM_ONLY + _DYNAMICS_MODEL + _AUX_OPTIMIZERS

    def _aux_objective_spec(self) -> dict[str, Any]:
        return {"aux_objective_class": NoAuxiliaryObjective, "aux_objective_kwargs": {}}


class ReconstructionSAC(ObjectiveSAC):
    """The paper's "Reconstruction" baseline: SAC-AE's pixel auto-encoder loss on DBC's agent.

    Objective: :class:`~sb3_dbc.objectives.ReconstructionObjective` (a fully connected layer and four 3x3, 32-channel
    transposed convolutions, stride 1 except the last with stride 2, ReLU between; L2 reconstruction of the
    observation from the latent plus ``latent_l2_coef * mean(||z||^2 / 2)``; decoder weight decay =
    ``dynamics_weight_decay``). The decoder mirrors the encoder's ``num_filters`` and ``num_layers`` (from
    ``policy_kwargs["features_extractor_kwargs"]``, 32 and 4 by default).

    Logged: ``reconstruction_loss``, ``latent_l2`` and DBCSAC's SAC keys.

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` (state vectors: an MLP decoder) or a policy class
    :param env: the environment
    :param args: DBCSAC's positional arguments after ``env``
    :param reconstruction_coef: weight of the reconstruction error
    :param latent_l2_coef: weight of the latent L2 penalty (SAC-AE: 1e-6)
    :param image_offset: subtracted from the [0, 1] images to form the target (0.5: SAC-AE's [-0.5, 0.5] range)
    :param kwargs: DBCSAC's keyword arguments, except the bisimulation and dynamics-model ones
    """

    def __init__(
        self,
        policy: str | type[DBCPolicy],
        env: GymEnv | str,
        *args: Any,
        reconstruction_coef: float = 1.0,
        latent_l2_coef: float = 1e-6,
        image_offset: float = 0.5,
        **kwargs: Any,
    ) -> None:
        _check_non_negative("reconstruction_coef", reconstruction_coef)
        _check_non_negative("latent_l2_coef", latent_l2_coef)
        if isinstance(image_offset, bool) or not isinstance(image_offset, (int, float)):
            raise ValueError(f"image_offset must be a number, got {image_offset!r}")
        self.reconstruction_coef = reconstruction_coef
        self.latent_l2_coef = latent_l2_coef
        self.image_offset = image_offset
        super().__init__(policy, env, *args, **kwargs)

    def _aux_objective_spec(self) -> dict[str, Any]:
        encoder_kwargs = self.policy_kwargs.get("features_extractor_kwargs") or {}
        return {
            "aux_objective_class": ReconstructionObjective,
            "aux_objective_kwargs": dict(
                observation_shape=tuple(self.observation_space.shape),
                reconstruction_coef=self.reconstruction_coef,
                latent_l2_coef=self.latent_l2_coef,
                image_offset=self.image_offset,
                num_filters=encoder_kwargs.get("num_filters", 32),
                num_layers=encoder_kwargs.get("num_layers", 4),
            ),
        }


class ContrastiveSAC(ObjectiveSAC):
    """The paper's "Contrastive" baseline: CPC (InfoNCE) of the next latent from the latent and action.

    Objective: :class:`~sb3_dbc.objectives.ContrastiveObjective`: a predictor ``W(z, a)`` scored against the batch's
    next latents (``s_ij = W(z_i, a_i) . k_j / temperature``), cross-entropy with the diagonal as positives.

    Logged: ``contrastive_loss``, ``contrastive_accuracy`` and DBCSAC's SAC keys.

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a policy class
    :param env: the environment
    :param args: DBCSAC's positional arguments after ``env``
    :param contrastive_coef: weight of the InfoNCE loss
    :param temperature: divides the scores
    :param contrastive_keys: ``"target"`` (target-encoder next latents) or ``"online"`` (online encoder, detached)
    :param kwargs: DBCSAC's keyword arguments, except the bisimulation and dynamics-model ones
    """

    def __init__(
        self,
        policy: str | type[DBCPolicy],
        env: GymEnv | str,
        *args: Any,
        contrastive_coef: float = 1.0,
        temperature: float = 1.0,
        contrastive_keys: str = "target",
        **kwargs: Any,
    ) -> None:
        _check_non_negative("contrastive_coef", contrastive_coef)
        if isinstance(temperature, bool) or not isinstance(temperature, (int, float)) or not temperature > 0:
            raise ValueError(f"temperature must be a number > 0, got {temperature!r}")
        _check_choice("contrastive_keys", contrastive_keys, CONTRASTIVE_KEYS)
        self.contrastive_coef = contrastive_coef
        self.temperature = temperature
        self.contrastive_keys = contrastive_keys
        super().__init__(policy, env, *args, **kwargs)

    def _aux_objective_spec(self) -> dict[str, Any]:
        return {
            "aux_objective_class": ContrastiveObjective,
            "aux_objective_kwargs": dict(
                contrastive_coef=self.contrastive_coef, temperature=self.temperature, keys=self.contrastive_keys
            ),
        }


class DeepMDPSAC(ObjectiveSAC):
    """DeepMDP (Gelada et al. 2019) on DBC's agent: latent transition and reward losses, no bisimulation term.

    Objective: :class:`~sb3_dbc.objectives.DeepMDPObjective`, with DBC's dynamics head (``transition_model``,
    ``ensemble_size`` keep DBCSAC's meaning and defaults) and a reward model on ``(z, a)``
    (``reward_input="latent_action"``) or DBC's reward decoder on the predicted next latent (``"next_latent"``:
    then this is exactly DBCSAC with the bisimulation term removed).

    Logged: ``transition_loss``, ``reward_loss`` and DBCSAC's SAC keys.

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a policy class
    :param env: the environment
    :param args: DBCSAC's positional arguments after ``env``
    :param reward_input: ``"latent_action"`` (DeepMDP) or ``"next_latent"`` (DBC's reward decoder)
    :param kwargs: DBCSAC's keyword arguments (``transition_model``, ``ensemble_size`` included), except the
        bisimulation ones (``bisim_coef``, ``bisim_distance`` and the variant options)
    """

    unused_arguments = _BISIM_ONLY

    def __init__(
        self, policy: str | type[DBCPolicy], env: GymEnv | str, *args: Any, reward_input: str = "latent_action", **kwargs: Any
    ) -> None:
        _check_choice("reward_input", reward_input, REWARD_INPUTS)
        self.reward_input = reward_input
        super().__init__(policy, env, *args, **kwargs)

    def _aux_objective_spec(self) -> dict[str, Any]:
        return {
            "aux_objective_class": DeepMDPObjective,
            "aux_objective_kwargs": dict(
                transition_model=self.transition_model, ensemble_size=self.ensemble_size, reward_input=self.reward_input
            ),
        }


class CastroBisimSAC(ObjectiveSAC):
    """Castro (2020)'s bisimulation encoder combined with DBC's SAC (the DBC paper's Section 6.3 comparison).

    Objective: :class:`~sb3_dbc.objectives.CastroBisimObjective`: a distance network ``psi`` (one hidden layer,
    ``psi_hidden`` = 729 wide, on the concatenated pair of latents) regressed onto
    ``|r_i - r_j| + gamma * psi_target(target_next_z_i, target_next_z_j)``; the loss trains ``psi`` and the
    encoder. ``phi``'s target network is DBCSAC's target encoder (``encoder_tau``); ``psi_target`` is averaged with
    ``psi_tau`` at the same moments (every ``target_update_interval`` updates).

    Logged: ``psi_loss``, ``psi_distance``, ``psi_target`` and DBCSAC's SAC keys.

    :param policy: ``"CnnPolicy"``, ``"MlpPolicy"`` or a policy class
    :param env: the environment
    :param args: DBCSAC's positional arguments after ``env``
    :param psi_hidden: hidden width of ``psi``
    :param psi_tau: Polyak rate of ``psi_target`` (1: a hard copy at each target update, as Castro does)
    :param psi_pairs: ``"all"`` (every ordered pair of the batch, Castro) or ``"permutation"`` (B pairs, as DBC)
    :param psi_coef: weight of the loss
    :param kwargs: DBCSAC's keyword arguments, except the bisimulation and dynamics-model ones
    """

    def __init__(
        self,
        policy: str | type[DBCPolicy],
        env: GymEnv | str,
        *args: Any,
        psi_hidden: int = 729,
        psi_tau: float = 0.05,
        psi_pairs: str = "all",
        psi_coef: float = 1.0,
        **kwargs: Any,
    ) -> None:
        if isinstance(psi_hidden, bool) or not isinstance(psi_hidden, int) or psi_hidden < 1:
            raise ValueError(f"psi_hidden must be an integer >= 1, got {psi_hidden!r}")
        if isinstance(psi_tau, bool) or not isinstance(psi_tau, (int, float)) or not 0.0 <= psi_tau <= 1.0:
            raise ValueError(f"psi_tau must be in [0, 1], got {psi_tau!r}")
        _check_choice("psi_pairs", psi_pairs, CASTRO_PAIRS)
        _check_non_negative("psi_coef", psi_coef)
        self.psi_hidden = psi_hidden
        self.psi_tau = psi_tau
        self.psi_pairs = psi_pairs
        self.psi_coef = psi_coef
        super().__init__(policy, env, *args, **kwargs)

    def _aux_objective_spec(self) -> dict[str, Any]:
        return {
            "aux_objective_class": CastroBisimObjective,
            "aux_objective_kwargs": dict(
                discount=self.gamma,
                hidden_dim=self.psi_hidden,
                psi_tau=self.psi_tau,
                pairs=self.psi_pairs,
                psi_coef=self.psi_coef,
            ),
        }


_VARIANTS_MOVED = (
    "BisimVariantSAC was removed: the bisimulation variants are options of DBCSAC. Use "
    "DBCSAC(policy, env, bisim_distance='mico' or 'simsr', mico_beta=..., simsr_reward_scale=..., "
    "latent_max_norm=..., intrinsic_reward_coef=...) (zoo: --algo dbcsac -conf zoo_configs/dbcsac_mico.yml, "
    "dbcsac_simsr.yml or dbcsac_robust.yml); a model saved by BisimVariantSAC loads with DBCSAC.load(path)"
)


class BisimVariantSAC:
    """Removed: the later bisimulation variants are options of :class:`~sb3_dbc.DBCSAC` (``bisim_distance``,
    ``mico_beta``, ``simsr_reward_scale``, ``latent_max_norm``, ``intrinsic_reward_coef``). The name is kept so that
    old code fails with that advice: constructing or loading raises a ``TypeError``.

    :param args: ignored
    :param kwargs: ignored
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(_VARIANTS_MOVED)

    @classmethod
    def load(cls, *args: Any, **kwargs: Any) -> NoReturn:
        """Refused with the same advice (load the file with ``DBCSAC.load``).

        :param args: ignored
        :param kwargs: ignored
        """
        raise TypeError(_VARIANTS_MOVED)


#: The comparison methods by rl_zoo3 algorithm name (see :func:`sb3_dbc.zoo.register_zoo`).
BASELINES: dict[str, type[ObjectiveSAC]] = {
    "encodersac": EncoderSAC,
    "reconstructionsac": ReconstructionSAC,
    "contrastivesac": ContrastiveSAC,
    "deepmdpsac": DeepMDPSAC,
    "castrobisimsac": CastroBisimSAC,
}
