"""tune_cpu_allocator: a freed large tensor stays in the process's heap for reuse instead of being unmapped (read
from glibc's own counters, ``mallinfo2``, in fresh processes because the setting is process-wide).

Counting page faults over rounds of allocations, as this test once did, depends on glibc's dynamic mmap threshold
and the heap's layout: the tuned process faulted 3.7x fewer pages on one machine and 5-20x on another. The counters
below do not vary: they say where the block went and whether freeing it gave it back.
"""

import ctypes
import platform
import subprocess
import sys

import pytest

from sb3_dbc.common.allocator import tune_cpu_allocator

MIB = 2**20
# The line between "the tensor went there" and "it did not" (the rest of the process moves a few KiB).
HALF_THE_TENSOR = 10 * MIB

# One 20 MiB tensor: above glibc's initial mmap threshold (128 KiB), below the tuned one (32 MiB).
WHERE_A_FREED_TENSOR_GOES = """
import ctypes, sys, torch as th
if sys.argv[1] == "tuned":
    from sb3_dbc.common.allocator import tune_cpu_allocator
    assert tune_cpu_allocator() is True and tune_cpu_allocator() is True  # idempotent
class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost".split()]
libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = MallInfo2
before = libc.mallinfo2()
tensor = th.empty(5 * 2**20, dtype=th.float32).fill_(1.0)
during = libc.mallinfo2()
del tensor
after = libc.mallinfo2()
# bytes mmapped for the tensor while it lived; free bytes the heap keeps after it is freed
print(during.hblkhd - before.hblkhd, after.fordblks - before.fordblks)
"""


def where_a_freed_tensor_goes(setting: str) -> tuple[int, int]:
    output = subprocess.run(
        [sys.executable, "-c", WHERE_A_FREED_TENSOR_GOES, setting], capture_output=True, text=True, check=True
    ).stdout
    mapped, kept = output.strip().splitlines()[-1].split()
    return int(mapped), int(kept)


def _has_mallinfo2() -> bool:
    try:
        return hasattr(ctypes.CDLL("libc.so.6"), "mallinfo2")  # glibc >= 2.33
    except OSError:
        return False


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc" or not _has_mallinfo2(), reason="mallopt/mallinfo2 are glibc's")
def test_a_freed_tensor_stays_in_the_heap_instead_of_being_unmapped():
    mapped, kept = where_a_freed_tensor_goes("default")
    # glibc's defaults: the block gets its own mapping, and freeing it unmaps it (the next step faults it in again).
    assert mapped >= HALF_THE_TENSOR and kept < HALF_THE_TENSOR, (mapped, kept)
    mapped, kept = where_a_freed_tensor_goes("tuned")
    # tuned: the block comes from the heap, and after it is freed the heap keeps it for the next allocation.
    assert mapped < HALF_THE_TENSOR and kept >= HALF_THE_TENSOR, (mapped, kept)


def test_it_does_nothing_and_says_so_without_glibc(monkeypatch):
    import sb3_dbc.common.allocator as allocator

    monkeypatch.setattr(allocator, "_applied", False)
    monkeypatch.setattr(allocator.platform, "libc_ver", lambda: ("", ""))
    assert tune_cpu_allocator() is False
