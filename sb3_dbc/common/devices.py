"""The torch device a model runs on: SB3's choice, with a warning where an asked-for device is not there.

SB3's ``get_device("cuda")`` returns the CPU when CUDA is not available, without a word: a run asked for on a GPU
would train for days on the CPU. :func:`resolve_device` makes the same choice and says so (``"auto"`` means "a GPU
if there is one", so its CPU fallback is silent).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import stable_baselines3
import torch as th
from stable_baselines3.common.utils import get_device

__all__ = ["resolve_device"]

#: Where the calls come from that are not the user's (the package's and SB3's constructors, ``load``).
_LIBRARY_FOLDERS = tuple(
    f"{folder}{os.sep}" for folder in (Path(__file__).resolve().parents[1], Path(stable_baselines3.__file__).resolve().parent)
)


def _outside_the_libraries() -> int:
    """The ``stacklevel`` of the innermost caller of :func:`resolve_device` outside sb3_dbc and SB3 (the user's
    ``DBCSAC(...)`` or ``DBCSAC.load(...)`` line)."""
    frame, level = sys._getframe(2), 2  # resolve_device's caller
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(_LIBRARY_FOLDERS):
        frame, level = frame.f_back, level + 1
    return level


def resolve_device(device: th.device | str = "auto") -> th.device:
    """SB3's ``get_device(device)``, with a ``UserWarning`` when ``device`` names CUDA and CUDA is not available
    (SB3 then uses the CPU without a word). ``"auto"`` falls back to the CPU silently, as it promises.

    :param device: ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:1"`` or a ``torch.device``
    :return: the device used
    """
    used = get_device(device)
    if isinstance(device, str) and device == "auto":
        return used
    asked = th.device(device)
    if asked.type != used.type:
        why = "this torch build has no CUDA" if th.version.cuda is None else "torch.cuda.is_available() is False"
        warnings.warn(
            f"device={str(device)!r} was asked for, but CUDA is not available ({why}): using {used} instead",
            UserWarning,
            stacklevel=_outside_the_libraries(),
        )
    return used
