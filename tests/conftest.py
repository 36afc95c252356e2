"""Test-wide settings."""

import gc
import os

import pytest

# MuJoCo's backend is read at the first dm-control import, which may happen before ``import sb3_dbc``.
os.environ.setdefault("MUJOCO_GL", "egl")


def _freeze_what_is_alive() -> None:
    """Leave every object alive now out of later garbage collections. imageio's PyAV plugin runs a full
    ``gc.collect()`` each time a video file closes (every probe and decode of a video background), and scanning all
    of torch, dm-control, rl_zoo3 and what earlier tests imported each time made those closes most of the video
    tests' time. Garbage is collected first, so only live objects are frozen; what the tests create is collected as
    before."""
    gc.collect()
    gc.freeze()


def pytest_collection_finish(session):
    _freeze_what_is_alive()


@pytest.fixture(autouse=True, scope="module")
def freeze_what_earlier_modules_left():
    """At each test module's start, also freeze what earlier modules imported lazily (sb3_dbc's lazy exports,
    rl_zoo3, matplotlib, ...): the previous module's fixtures are torn down by then."""
    _freeze_what_is_alive()
