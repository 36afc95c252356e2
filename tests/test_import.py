"""A light import: ``import sb3_dbc`` and ``from sb3_dbc import DBCSAC`` load none of the heavy packages (dm-control,
MuJoCo, Ray, ...) until a name that needs them is used, and still register every Gymnasium id."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from dm_control import suite

import sb3_dbc
import sb3_dbc.analysis
import sb3_dbc.envs
from sb3_dbc.common.lazy_exports import lazy_exports
from sb3_dbc.envs.registration import SUITE_TASKS

REPO = Path(__file__).resolve().parents[1]

#: What a bare import must not load (each takes seconds, or is an extra).
HEAVY = ("dm_control", "shimmy", "mujoco", "ray", "matplotlib", "sklearn")

#: The packages that re-export names lazily.
LAZY_PACKAGES = (sb3_dbc, sb3_dbc.envs, sb3_dbc.analysis)


def run_fresh(script: str, **environ: str | None) -> dict:
    """Run ``script`` in a fresh interpreter with ``environ`` over this one's (``None`` unsets a variable) and return
    what it prints as JSON on its last line."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    for name, value in environ.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    prelude = f"import json, sys\nHEAVY = {HEAVY!r}\ndef heavy(): return sorted(m for m in HEAVY if m in sys.modules)\n"
    result = subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(script)], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_a_bare_import_loads_no_heavy_package_and_registers_the_ids():
    found = run_fresh(
        """
        import os
        import gymnasium as gym
        import sb3_dbc
        bare = heavy()
        opencv = "cv2" in sys.modules  # only the backgrounds draw with it (SB3 imports it with its algorithms)
        gl = os.environ["MUJOCO_GL"]
        ids = sorted(name for name in gym.registry if name.startswith("sb3_dbc/"))
        from sb3_dbc import DBCSAC
        after_dbcsac = heavy()
        env = gym.make("sb3_dbc/cartpole-swingup-v0", image_size=32, render_quality="fast")
        obs, _ = env.reset(seed=0)
        print(json.dumps({"bare": bare, "opencv": opencv, "gl": gl, "ids": ids, "dbcsac": after_dbcsac,
                          "shape": list(obs.shape), "made": heavy(), "name": DBCSAC.__name__}))
        """,
        MUJOCO_GL=None,
    )
    assert found["bare"] == [] and found["dbcsac"] == [], found
    assert not found["opencv"]
    assert found["gl"] == "egl"  # set on import where unset
    assert "sb3_dbc/cartpole-swingup-v0" in found["ids"] and "sb3_dbc/cheetah-run-video-v0" in found["ids"]
    assert "sb3_dbc/highway-v0" in found["ids"] and len(found["ids"]) > len(SUITE_TASKS)
    assert found["shape"][-2:] == [32, 32] or found["shape"][:2] == [32, 32], found["shape"]
    assert {"dm_control", "mujoco", "shimmy"} <= set(found["made"])  # made on demand, through the entry point
    assert found["name"] == "DBCSAC"


def test_the_method_module_alone_loads_no_heavy_package():
    found = run_fresh(
        """
        import os
        from sb3_dbc.dbc import DBCSAC
        import sb3_dbc
        loaded = heavy()
        # a subpackage is still reachable as an attribute, as when the package imported them all
        same = sb3_dbc.checkpoints.resume is sb3_dbc.resume
        print(json.dumps({"heavy": loaded, "gl": os.environ["MUJOCO_GL"], "same": same}))
        """,
        MUJOCO_GL="glfw",
    )
    assert found == {"heavy": [], "gl": "glfw", "same": True}  # a user's MUJOCO_GL is kept


@pytest.mark.parametrize("package", LAZY_PACKAGES, ids=lambda package: package.__name__)
def test_every_public_name_resolves_and_is_listed(package):
    lazy = {name for names in package._LAZY_EXPORTS.values() for name in names}
    assert lazy <= set(package.__all__), sorted(lazy - set(package.__all__))
    assert len(package.__all__) == len(set(package.__all__))
    assert set(package.__all__) <= set(dir(package))
    for module, names in package._LAZY_EXPORTS.items():
        for name in names:
            assert getattr(package, name) is getattr(sys.modules[module], name), (package.__name__, name)
    for name in package.__all__:
        assert getattr(package, name) is not None
    namespace: dict = {}
    exec(f"from {package.__name__} import *", namespace)
    assert set(package.__all__) <= set(namespace)
    with pytest.raises(AttributeError, match=rf"module '{package.__name__}' has no attribute 'no_such_name'"):
        package.no_such_name  # noqa: B018


def test_lazy_exports_refuses_a_name_from_two_modules():
    with pytest.raises(ValueError, match=r"pkg: 'x' is re-exported from both pkg.a and pkg.b"):
        lazy_exports("pkg", {"pkg.a": ("x",), "pkg.b": ("x", "y")}, {})


def test_the_registered_suite_tasks_are_dm_controls():
    # The registration lists the tasks itself so as not to import dm_control.suite; this catches a dm-control upgrade.
    assert SUITE_TASKS == suite.ALL_TASKS, "update sb3_dbc.envs.registration.SUITE_TASKS to the installed dm-control"
