"""Freezing a model's observation encoders (:func:`freeze_encoder`), below the algorithms in the layering: the
algorithms' ``load`` re-applies it, and :mod:`sb3_dbc.analysis.transfer` (which imports the algorithms) builds on it.
"""

from __future__ import annotations

from stable_baselines3.common.base_class import BaseAlgorithm
from torch import nn

from sb3_dbc.common.torch_layers import DetachedTrunkExtractor

__all__ = ["encoder_modules", "freeze_encoder"]


def encoder_modules(model: BaseAlgorithm) -> list[nn.Module]:
    """The distinct observation encoders of ``model`` that :func:`transfer_encoder` copies and :func:`freeze_encoder`
    freezes: the critic's, the target critic's and the actor's (when the actor has its own).

    For ``DBCSAC`` these are the encoder and the target encoder; the actor reads the encoder's conv trunk (shared)
    through its own Linear + LayerNorm head, which belongs to the actor and stays trainable. For plain ``SAC`` (which
    gives the actor its own extractor) all three extractors; on-policy models: their features extractors.

    :param model: an SB3 model.
    :return: the modules, each once.
    """
    if not isinstance(model, BaseAlgorithm):
        raise TypeError(f"Expected a Stable-Baselines3 model (e.g. DBCSAC, SAC), got {type(model).__name__}.")
    policy = model.policy
    candidates = []
    for part_name in ("critic", "critic_target", "actor"):
        part = getattr(policy, part_name, None)
        candidates.append(getattr(part, "features_extractor", None))
    for name in ("features_extractor", "pi_features_extractor", "vf_features_extractor"):
        candidates.append(getattr(policy, name, None))
    modules: list[nn.Module] = []
    for module in candidates:
        # A DetachedTrunkExtractor is DBC's actor view: its trunk is the encoder's (listed already), its head the actor's.
        if isinstance(module, nn.Module) and not isinstance(module, DetachedTrunkExtractor):
            if all(module is not other for other in modules):
                modules.append(module)
    if not modules:
        raise TypeError(f"{type(model).__name__}'s policy has no features extractor to transfer or freeze.")
    return modules


def _parameters_to_buffers(module: nn.Module) -> None:
    for submodule in module.modules():
        for name, parameter in list(submodule.named_parameters(recurse=False)):
            delattr(submodule, name)
            # Same storage, same state-dict key (buffers are saved like parameters); no longer seen by optimizers,
            # requires_grad_() calls or Polyak updates, and no gradient is computed for it.
            submodule.register_buffer(name, parameter.detach())


def freeze_encoder(model: BaseAlgorithm) -> BaseAlgorithm:
    """Freeze the observation encoders of ``model`` (see :func:`encoder_modules`) for all further training.

    Their weights become buffers: they keep their state-dict keys (so ``save``/``load`` work unchanged) but are no
    longer parameters, so no optimizer updates them, no gradient is computed for them, and Polyak averaging leaves the
    target encoder equal to the encoder. The Q heads, the actor (for DBCSAC including its own head on the shared
    trunk), the dynamics model and the entropy coefficient keep training.

    For the methods of this package (:class:`~sb3_dbc.ObjectiveSAC` and its subclasses: DBCSAC, EncoderSAC, ...)
    freezing is saved with the model (``model.encoder_frozen``) and their ``load`` re-applies it. SB3's own classes
    (``SAC``, ``PPO``, ...) load the encoder trainable: call ``freeze_encoder(model)`` again after their ``load()``.
    Freezing an already frozen model changes nothing.

    :param model: an SB3 model.
    :return: the same model.
    """
    for module in encoder_modules(model):
        _parameters_to_buffers(module)
    if hasattr(model, "encoder_frozen"):
        model.encoder_frozen = True  # ObjectiveSAC's saved attribute: its load freezes the loaded encoder again
    return model
