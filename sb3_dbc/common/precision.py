"""bfloat16 mixed precision for the gradient step: hardware detection and the autocast context.

Under ``precision="bf16"`` the convolutions of the gradient step (the conv trunk, most of an update's arithmetic on
pixels) and the first Linear of the latent heads (flattened features -> latent, the widest matrix product) run in
bfloat16 under ``torch.autocast``: AMX / AVX512-BF16 on a CPU, tensor cores on a GPU. Everything after that (the
heads' LayerNorm, the actor and critic MLPs, the objectives and every loss) runs in float32, as do the weights, their
gradients and the optimizer states. An
objective may let its own forward run under autocast (``AuxiliaryObjective.bf16_autocast``, the reconstruction
decoder's deconvolutions); it then casts its networks' outputs to float32 before its losses.

Not the whole gradient step: autocast over the MLPs and output layers too learns worse from pixels
(``docs/precision.md``), and the convolutions and the heads' Linear alone keep most of the speed.
"""

from __future__ import annotations

import contextlib

import torch as th

from sb3_dbc.common.checks import check_choice

#: Accepted values of ``precision``.
PRECISIONS = ("float32", "bf16", "auto")


def bf16_supported(device: th.device | str) -> bool:
    """Whether ``device`` computes bfloat16 natively: a CUDA device with bf16 support, or a CPU with AMX tiles or
    AVX512-BF16 (without them, PyTorch emulates bfloat16 on a CPU, slower than float32)."""
    device = th.device(device)
    if device.type == "cuda":
        return th.cuda.is_available() and th.cuda.is_bf16_supported()
    if device.type == "cpu":
        checks = [getattr(th.cpu, name, None) for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")]
        return any(check is not None and check() for check in checks)
    return False


def check_precision(precision: str, device: th.device | str) -> None:
    """Refuse an unknown ``precision``, and ``"bf16"`` on a device without native bfloat16 (naming the device)."""
    check_choice("precision", precision, PRECISIONS)
    if precision == "bf16" and not bf16_supported(device):
        raise ValueError(
            f"precision='bf16' needs native bfloat16 on {th.device(device)} (a CUDA GPU with bf16 support, or a CPU "
            "with AMX or AVX512-BF16), which this machine lacks: use precision='float32', or 'auto' to pick bf16 only "
            "where it is supported"
        )


def uses_bf16(precision: str, device: th.device | str) -> bool:
    """Whether ``precision`` runs the gradient step in bfloat16 on ``device`` (``"auto"``: where it is supported).

    :raises ValueError: ``"bf16"`` on a device without native bfloat16, or an unknown value
    """
    check_precision(precision, device)
    return precision == "bf16" or (precision == "auto" and bf16_supported(device))


def autocast(device: th.device | str, enabled: bool) -> contextlib.AbstractContextManager:
    """``torch.autocast`` to bfloat16 on ``device`` if ``enabled``, else a context that does nothing."""
    if not enabled:
        return contextlib.nullcontext()
    return th.autocast(device_type=th.device(device).type, dtype=th.bfloat16)
