"""tune_cpu_allocator: freed large tensors stay in the process (measured by page faults, in fresh processes because
the setting is process-wide)."""

import platform
import subprocess
import sys

import pytest

from sb3_dbc.common.allocator import tune_cpu_allocator

# Ten 20 MiB tensors (each above glibc's initial mmap threshold), touched, freed, five times after a first round.
FAULTS_OF_FIVE_ROUNDS = """
import resource, sys, torch as th
if sys.argv[1] == "tuned":
    from sb3_dbc.common.allocator import tune_cpu_allocator
    assert tune_cpu_allocator() is True and tune_cpu_allocator() is True  # idempotent
def one_round():
    maps = [th.empty(5 * 2**20, dtype=th.float32).fill_(1.0) for _ in range(10)]
    del maps
one_round()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    one_round()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def minor_faults(setting: str) -> int:
    output = subprocess.run(
        [sys.executable, "-c", FAULTS_OF_FIVE_ROUNDS, setting], capture_output=True, text=True, check=True
    ).stdout
    return int(output.strip().splitlines()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_freed_tensors_are_reused_instead_of_faulted_in_again():
    default, tuned = minor_faults("default"), minor_faults("tuned")
    # Under glibc's defaults the heap's top is trimmed and refaulted each round (tens of thousands of faults here);
    # tuned, the rounds after the first reuse the same blocks.
    assert tuned * 4 < default, (tuned, default)


def test_it_does_nothing_and_says_so_without_glibc(monkeypatch):
    import sb3_dbc.common.allocator as allocator

    monkeypatch.setattr(allocator, "_applied", False)
    monkeypatch.setattr(allocator.platform, "libc_ver", lambda: ("", ""))
    assert tune_cpu_allocator() is False
