"""Native libraries that must load in a given order: Triton before Mesa's LLVM.

On a Linux machine without a GPU driver, MuJoCo's EGL (and OSMesa) renders with Mesa's llvmpipe, which brings its
own LLVM into the process's global symbol table when dm-control sets up rendering. PyTorch's CUDA wheels (what
``pip install torch`` gives on Linux, also on machines without a GPU) install Triton, whose ``libtriton`` carries
another LLVM; torch imports it lazily (the first optimizer loads ``torch._dynamo``, which imports Triton). Loaded
after Mesa, libtriton's LLVM calls bind to Mesa's ABI-incompatible copy (the first library loaded wins) and the
interpreter dies with a segmentation fault. Loaded first, Triton keeps its own, and Mesa works either way.

dm-control's EGL renderer opens its display when ``dm_control`` is imported, so Triton has to come before that
import, wherever it happens (in this package or in a user's script). ``import sb3_dbc`` calls
:func:`preload_triton_before_rendering`, which waits for that first import instead of importing Triton itself: a
process that never imports dm-control or MuJoCo never loads Triton.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence
    from importlib.machinery import ModuleSpec
    from types import ModuleType

__all__ = ["RENDERING_PACKAGES", "preload_triton", "preload_triton_before_rendering"]

#: The MuJoCo backends that may render through Mesa's llvmpipe.
MESA_BACKENDS = ("egl", "osmesa")
#: The packages whose import may set up MuJoCo's rendering (dm-control's EGL renderer opens a display on import).
RENDERING_PACKAGES = ("dm_control", "mujoco")


def preload_triton() -> bool:
    """Import Triton now if it is installed and MuJoCo renders through EGL or OSMesa, so that it loads before Mesa
    (see the module). :func:`preload_triton_before_rendering` calls it just before dm-control or MuJoCo is imported.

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


class _TritonBeforeRendering:
    """A finder of ``sys.meta_path`` that finds nothing: at the first import of one of :data:`RENDERING_PACKAGES` it
    calls :func:`preload_triton`, then lets the regular finders import the package (a plain class: ``importlib.abc``
    would import ``importlib.resources`` and more at ``import sb3_dbc``)."""

    def __init__(self) -> None:
        self.done = False

    def find_spec(self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None) -> ModuleSpec | None:
        if not self.done and fullname in RENDERING_PACKAGES:
            # Stays in sys.meta_path, inert: the import system iterates that very list while it calls us.
            self.done = True
            preload_triton()
        return None


def preload_triton_before_rendering() -> bool:
    """Make :func:`preload_triton` run just before dm-control or MuJoCo is first imported in this process, by
    whichever module imports it (see the module); at once if one of them already is. Idempotent. ``import sb3_dbc``
    calls it.

    :return: whether the preload waits for that import (``False`` where it ran at once or already ran)
    """
    if any(name in sys.modules for name in RENDERING_PACKAGES):
        preload_triton()  # still first where only the bindings are in, not dm-control's renderer
        return False
    finders = [finder for finder in sys.meta_path if isinstance(finder, _TritonBeforeRendering)]
    if finders:
        return not finders[0].done
    sys.meta_path.insert(0, _TritonBeforeRendering())
    return True
