"""benchmarks/env_speed.py: its arguments per env family and one tiny highway timing (every distractor kind)."""

from __future__ import annotations

import importlib.util
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from benchmark_modules import load_benchmark

from sb3_dbc.envs.distractor_registry import DISTRACTORS  # noqa: E402

needs_highway = pytest.mark.skipif(
    importlib.util.find_spec("highway_env") is None, reason='highway-env is not installed (pip install "sb3-dbc[driving]")'
)


def test_image_size_per_family():
    env_speed = load_benchmark("env_speed")
    assert env_speed.parse_arguments([]).image_size == 84
    assert env_speed.parse_arguments(["--image-size", "64"]).image_size == 64
    assert env_speed.parse_arguments(["--family", "highway"]).image_size == (48, 96)
    quick = env_speed.parse_arguments(["--family", "highway", "--image-size", "32", "64", "--quick"])
    assert (quick.image_size, quick.rounds, quick.steps) == ((32, 64), 3, 10)
    for argv in (["--image-size", "32", "64"], ["--family", "highway", "--image-size", "32"]):
        with pytest.raises(SystemExit):
            env_speed.parse_arguments(argv)


@needs_highway
def test_highway_speed_times_the_peer_and_every_distractor_kind(capsys):
    env_speed = load_benchmark("env_speed")
    times = env_speed.highway_speed((32, 64), rounds=2, steps=3)
    assert list(times) == [env_speed.HIGHWAY_PEER, *(f"sb3_dbc {kind}" for kind in DISTRACTORS)]
    assert all(len(values) == 2 and min(values) > 0 for values in times.values())
    env_speed.print_highway_speed(times, (32, 64), 3)
    printed = capsys.readouterr().out
    assert "32x64, median of 2 rounds of 3 steps" in printed and "(x1.00 the peer)" in printed
