"""Native libraries that must load in a given order: Triton before Mesa's LLVM.

On a Linux machine without a GPU driver, MuJoCo's EGL (and OSMesa) renders with Mesa's llvmpipe, which brings its
own LLVM into the process's global symbol table when dm-control sets up rendering. PyTorch's CUDA wheels (what
``pip install torch`` gives on Linux, also on machines without a GPU) install Triton, whose ``libtriton`` carries
another LLVM; torch imports it lazily (the first optimizer loads ``torch._dynamo``, which imports Triton). Loaded
after Mesa, libtriton's LLVM calls bind to Mesa's ABI-incompatible copy (the first library loaded wins) and the
interpreter dies with a segmentation fault. Loaded first, Triton keeps its own, and Mesa works either way.
"""

from __future__ import annotations

import importlib
import importlib.util
import os

__all__ = ["preload_triton"]

#: The MuJoCo backends that may render through Mesa's llvmpipe.
MESA_BACKENDS = ("egl", "osmesa")


def preload_triton() -> bool:
    """Import Triton now if it is installed and MuJoCo renders through EGL or OSMesa, so that it loads before Mesa
    (see the module). ``import sb3_dbc`` calls it before its first dm-control import.

    :return: whether Triton was imported (already-imported counts)
    """
    if os.environ.get("MUJOCO_GL", "").lower() not in MESA_BACKENDS:
        return False
    try:
        found = importlib.util.find_spec("triton") is not None
    except ValueError:  # a module named triton without a spec (e.g. a stub in sys.modules)
        found = True
    if not found:
        return False
    importlib.import_module("triton")
    return True
