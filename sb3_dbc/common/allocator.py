"""glibc's ``malloc`` set up for training loops, which allocate and free the same large tensors at every gradient step.

PyTorch takes its CPU tensors from the C library's ``malloc``. glibc serves a block above its mmap threshold (128 KiB
at start, raised as large blocks are freed, at most 32 MiB on 64-bit Linux) with a fresh ``mmap`` that ``free``
unmaps again, and it gives free memory at the top of its heap back to the kernel once there is more than its trim
threshold (twice the mmap threshold). A gradient step on 84x84 frame stacks allocates and frees hundreds of MB of
activations (a 128 x 32 x 41 x 41 conv map is 14 MB in bfloat16), so under the defaults most steps fault those
pages in again and the kernel zeroes each of them first. :func:`tune_cpu_allocator` fixes both thresholds (the mmap
threshold at glibc's maximum, trimming off), so that freed blocks stay in the process and the next step reuses them.
Nothing computed changes; the time it saves is measured in ``docs/step_profile.md``.

The price is memory: the process keeps its peak heap instead of shrinking between steps (the trade PyTorch's CUDA
caching allocator makes on GPUs). Blocks above 32 MiB are still mapped and unmapped per use. The setting is
process-wide and lasts until the process ends; the ``sb3-dbc`` command line and the benchmark sweeps apply it to
the processes they start. Elsewhere than glibc (macOS, Windows, musl) it does nothing and says so.
"""

from __future__ import annotations

import ctypes
import platform
import sys

__all__ = ["tune_cpu_allocator"]

# mallopt(3) parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: glibc's largest accepted mmap threshold: DEFAULT_MMAP_THRESHOLD_MAX, 4 MiB * sizeof(long) (32 MiB on 64-bit).
MAX_MMAP_THRESHOLD = 4 * 1024 * 1024 * ctypes.sizeof(ctypes.c_long)
#: Free memory at the heap's top kept before any is returned to the kernel (mallopt takes an int).
TRIM_THRESHOLD = 2**31 - 1

_applied = False


def tune_cpu_allocator() -> bool:
    """Keep freed CPU memory in the process for reuse, instead of returning it to the kernel after every large
    tensor (see the module). Process-wide, idempotent, and cannot be undone within the process.

    :return: ``True`` when glibc accepted both settings (now or at an earlier call); ``False`` where the C library is
        not glibc (nothing is changed there).
    """
    global _applied
    if _applied:
        return True
    if not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL("libc.so.6")
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success; fixing the mmap threshold also stops glibc's dynamic adjustment of both.
    _applied = (
        libc.mallopt(_M_MMAP_THRESHOLD, MAX_MMAP_THRESHOLD) == 1 and libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    )
    return _applied
