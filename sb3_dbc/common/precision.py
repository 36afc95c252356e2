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


def _cuda_index(device: th.device) -> int:
    return device.index if device.index is not None else th.cuda.current_device()


def bf16_supported(device: th.device | str) -> bool:
    """Whether ``device`` computes bfloat16 natively: a CUDA GPU of compute capability 8.0 or newer (Ampere and later,
    bfloat16 tensor cores), a ROCm GPU, or a CPU with AMX tiles or AVX512-BF16. Elsewhere PyTorch emulates bfloat16,
    slower than float32: ``torch.cuda.is_bf16_supported()`` also says True for an older GPU (a V100, a T4) that can
    only emulate it, so the compute capability decides here."""
    device = th.device(device)
    if device.type == "cuda":
        if not th.cuda.is_available():
            return False
        if th.version.hip:
            return th.cuda.is_bf16_supported()
        return tuple(th.cuda.get_device_capability(_cuda_index(device))) >= (8, 0)
    if device.type == "cpu":
        checks = [getattr(th.cpu, name, None) for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")]
        return any(check is not None and check() for check in checks)
    return False


def describe_device(device: th.device | str) -> str:
    """``device`` and what decides its bfloat16 support, for messages: ``"cuda:0 (NVIDIA H100 80GB HBM3, compute
    capability 9.0)"``, ``"cpu (AVX512-BF16)"``, ``"cpu (no AMX or AVX512-BF16)"``."""
    device = th.device(device)
    if device.type == "cuda" and th.cuda.is_available():
        index = _cuda_index(device)
        if th.version.hip:
            return f"cuda:{index} ({th.cuda.get_device_name(index)}, ROCm)"
        major, minor = th.cuda.get_device_capability(index)
        return f"cuda:{index} ({th.cuda.get_device_name(index)}, compute capability {major}.{minor})"
    if device.type == "cpu":
        names = {"_is_amx_tile_supported": "AMX", "_is_avx512_bf16_supported": "AVX512-BF16"}
        found = [label for name, label in names.items() if getattr(th.cpu, name, lambda: False)()]
        return f"cpu ({' and '.join(found) if found else 'no AMX or AVX512-BF16'})"
    return str(device)


#: The devices ``precision="auto"`` has been resolved on in this process (each is announced once).
_ANNOUNCED: set[str] = set()


def check_precision(precision: str, device: th.device | str) -> None:
    """Refuse an unknown ``precision``, and ``"bf16"`` on a device without native bfloat16 (naming the device).
    ``"auto"`` prints, once per process and device, which precision it picks there and why."""
    check_choice("precision", precision, PRECISIONS)
    if precision == "bf16" and not bf16_supported(device):
        raise ValueError(
            f"precision='bf16' needs native bfloat16 on {describe_device(device)}, which it lacks (a CUDA GPU of "
            "compute capability 8.0 or newer, or a CPU with AMX or AVX512-BF16): use precision='float32', or 'auto' to "
            "pick bf16 only where it is supported"
        )
    if precision == "auto":
        described = describe_device(device)
        if described not in _ANNOUNCED:
            _ANNOUNCED.add(described)
            picked = "bf16 mixed precision" if bf16_supported(device) else "float32 (no native bfloat16)"
            print(f"precision='auto' on {described}: {picked}")


def resolve_precision(precision: str, device: th.device | str) -> str:
    """The precision ``precision`` trains in on ``device``: ``"bf16"`` or ``"float32"`` (``"auto"``: bf16 where the
    device has native bfloat16, see :func:`bf16_supported`).

    :raises ValueError: ``"bf16"`` on a device without native bfloat16, or an unknown value
    """
    check_precision(precision, device)
    return "bf16" if precision == "bf16" or (precision == "auto" and bf16_supported(device)) else "float32"


def uses_bf16(precision: str, device: th.device | str) -> bool:
    """Whether ``precision`` runs the gradient step in bfloat16 on ``device`` (``"auto"``: where it is supported).

    :raises ValueError: ``"bf16"`` on a device without native bfloat16, or an unknown value
    """
    return resolve_precision(precision, device) == "bf16"


def autocast(device: th.device | str, enabled: bool) -> contextlib.AbstractContextManager:
    """``torch.autocast`` to bfloat16 on ``device`` if ``enabled``, else a context that does nothing."""
    if not enabled:
        return contextlib.nullcontext()
    return th.autocast(device_type=th.device(device).type, dtype=th.bfloat16)
