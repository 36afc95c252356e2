"""sb3_dbc.common.native_libraries: Triton loads before dm-control's rendering brings in Mesa's LLVM."""

import os
import subprocess
import sys

from sb3_dbc.common import native_libraries
from sb3_dbc.common.native_libraries import preload_triton


def _with_fake_triton(tmp_path, mujoco_gl: str, code: str) -> list[str]:
    # A stand-in Triton that records whether dm-control was imported before it.
    (tmp_path / "triton").mkdir(exist_ok=True)
    (tmp_path / "triton" / "__init__.py").write_text(
        "import sys\nAFTER_DM_CONTROL = any(name.startswith('dm_control') for name in sys.modules)\n"
    )
    path = os.pathsep.join([str(tmp_path), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "PYTHONPATH": path, "MUJOCO_GL": mujoco_gl}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()


def test_import_sb3_dbc_loads_triton_before_dm_control(tmp_path):
    # Not on `import sb3_dbc` itself (which imports neither), but at the first import of dm-control or MuJoCo.
    code = (
        "import sys, sb3_dbc; print('triton' in sys.modules); from sb3_dbc.envs.dmc import make_dmc_env; "
        "print('triton' in sys.modules, sys.modules['triton'].AFTER_DM_CONTROL, 'dm_control.mujoco' in sys.modules)"
    )
    assert _with_fake_triton(tmp_path, "egl", code) == ["False", "True", "False", "True"]
    code = "import sys, sb3_dbc, mujoco; print(sys.modules['triton'].AFTER_DM_CONTROL, 'mujoco' in sys.modules)"
    assert _with_fake_triton(tmp_path, "egl", code) == ["False", "True"]
    code = (
        "import sys, sb3_dbc; from sb3_dbc.common.native_libraries import preload_triton_before_rendering as hook; "
        "print(hook(), sum(type(finder).__name__ == '_TritonBeforeRendering' for finder in sys.meta_path))"
    )
    assert _with_fake_triton(tmp_path, "egl", code) == ["True", "1"]  # idempotent: one hook
    # dm-control imported first: Triton loads at once, as early as it still can
    code = "import sys, dm_control, sb3_dbc; print('triton' in sys.modules, sys.modules['triton'].AFTER_DM_CONTROL)"
    assert _with_fake_triton(tmp_path, "egl", code) == ["True", "True"]


def test_triton_is_left_alone_without_a_mesa_backend_or_without_triton(tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    assert preload_triton() is False
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(native_libraries.importlib.util, "find_spec", lambda name: None)
    assert preload_triton() is False
    code = "import sys, sb3_dbc, dm_control; print('triton' in sys.modules)"
    assert _with_fake_triton(tmp_path, "glfw", code) == ["False"]
