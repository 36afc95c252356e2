"""Checks and ranges of the arguments that every env builder (dm-control, highway) takes the same way.

The checks themselves are those of :mod:`sb3_dbc.common.checks`; this module only fixes the accepted ranges and
one composite argument (an image size given as one side or a pair).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_dbc.common.checks import ArgumentTypeError, check_choice, check_int

__all__ = [
    "ACTION_REPEAT_RANGE",
    "FRAME_STACK_RANGE",
    "IMAGE_SIZE_RANGE",
    "RENDER_MODES",
    "SEED_RANGE",
    "check_image_size",
    "check_render_mode",
    "check_seed",
]

#: Accepted ranges (inclusive).
IMAGE_SIZE_RANGE = (16, 512)
FRAME_STACK_RANGE = (1, 16)
ACTION_REPEAT_RANGE = (1, 32)
SEED_RANGE = (0, 2**32 - 1)
#: Render modes accepted by ``render_mode``.
RENDER_MODES = (None, "rgb_array")


def check_image_size(image_size: int | Sequence[int]) -> tuple[int, int]:
    """Return ``(height, width)`` from one side or a ``(height, width)`` pair, each in :data:`IMAGE_SIZE_RANGE`."""
    if isinstance(image_size, (int, np.integer)) and not isinstance(image_size, bool):
        size = check_int("image_size", image_size, *IMAGE_SIZE_RANGE)
        return size, size
    if isinstance(image_size, Sequence) and not isinstance(image_size, str) and len(image_size) == 2:
        height = check_int("image_size height", image_size[0], *IMAGE_SIZE_RANGE)
        width = check_int("image_size width", image_size[1], *IMAGE_SIZE_RANGE)
        return height, width
    raise ArgumentTypeError(
        f"image_size must be an int or a (height, width) pair of ints in {list(IMAGE_SIZE_RANGE)}, "
        f"got {image_size!r} ({type(image_size).__name__})"
    )


def check_seed(seed: int | None) -> int | None:
    """Return ``seed`` as an ``int`` in :data:`SEED_RANGE`, or None."""
    return None if seed is None else check_int("seed", seed, *SEED_RANGE)


def check_render_mode(render_mode: str | None) -> str | None:
    """Return ``render_mode`` if it is one of :data:`RENDER_MODES`."""
    return check_choice("render_mode", render_mode, RENDER_MODES)
