"""The difficulty presets of the distraction suites for ``make_dmc_env(difficulty=...)``: the Distracting Control
Suite's levels (Stone et al. 2021) and DMC-GB's colour presets, and the suite's figures they are made of."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sb3_dbc.common.checks import check_choice

__all__ = [
    "DCS_DEFAULT_FLOOR_ALPHA",
    "DCS_FLOOR_ALPHAS",
    "DCS_SCALES",
    "DCS_VIDEO_COUNTS",
    "DIFFICULTY_ID_INFIXES",
    "DIFFICULTY_PRESETS",
    "dcs_floor_alpha",
    "resolve_difficulty",
]

# The Distracting Control Suite's figures (Stone et al. 2021); the colour and camera axes' are in
# sb3_dbc.envs.scene_axes.
#: Difficulty scale of each DCS level.
DCS_SCALES = {"easy": 0.1, "medium": 0.2, "hard": 0.3}
#: Background videos of each DCS level (None: all of them).
DCS_VIDEO_COUNTS: dict[str, int | None] = {"easy": 4, "medium": 8, "hard": None}
#: Ground-plane alpha of the suite's video backgrounds, per domain (the floor drawn with this opacity over the
#: video; 0: the video shows through the floor), and for every other domain.
DCS_FLOOR_ALPHAS = {"reacher": 0.0, "walker": 1.0, "cheetah": 1.0}
DCS_DEFAULT_FLOOR_ALPHA = 0.3


def dcs_floor_alpha(domain: str) -> float:
    """The Distracting Control Suite's ground-plane alpha of ``domain``: 0 for reacher, 1 for walker and cheetah,
    0.3 otherwise (``make_dmc_env(floor_alpha="dcs")``)."""
    return DCS_FLOOR_ALPHAS.get(domain, DCS_DEFAULT_FLOOR_ALPHA)


def _dcs_preset(level: str) -> dict[str, Any]:
    scale = DCS_SCALES[level]
    return {
        "color_scale": scale,
        "camera_scale": scale,
        "distractor": "video",
        "video_count": DCS_VIDEO_COUNTS[level],
        "floor_alpha": "dcs",
        "background_dynamic": False,
    }


#: ``make_dmc_env(difficulty=...)`` presets: name -> keyword arguments they default (explicit arguments win).
#: "easy" / "medium" / "hard": the Distracting Control Suite's levels, all three axes (colour and camera at the
#: level's scale; a video background limited to the level's video count, of the user's files or of the bundled
#: photographs, behind the floor drawn with the suite's per-domain ground-plane alpha, :func:`dcs_floor_alpha`;
#: every axis static, as the suite's default ``dynamic=False``: the background is one frame per episode; give
#: ``color_dynamic``, ``camera_dynamic``, ``background_dynamic`` for the dynamic setting).
#: "color_easy" / "color_hard": colour only, after
#: DMC-GB's names; DMC-GB samples fixed colour sets (agent, floor, sky) that we do not reproduce, so these are our
#: own settings: agent colours at scale 0.1, and agent and floor colours at scale 0.5.
DIFFICULTY_PRESETS: dict[str, dict[str, Any]] = {
    **{level: _dcs_preset(level) for level in DCS_SCALES},
    "color_easy": {"color_scale": 0.1},
    "color_hard": {"color_scale": 0.5, "color_floor": True},
}


#: Env id infix of each preset (``sb3_dbc/<domain>-<task>-<infix>-v0``): the DCS levels are prefixed, so that the
#: ids say which suite they follow ("dcs_easy"); DMC-GB's names are kept as they are.
DIFFICULTY_ID_INFIXES: dict[str, str] = {
    **{f"dcs_{level}": level for level in DCS_SCALES},
    "color_easy": "color_easy",
    "color_hard": "color_hard",
}


def resolve_difficulty(difficulty: str | None, given: Mapping[str, Any]) -> dict[str, Any]:
    """The preset's keyword arguments overridden by those ``given`` explicitly (the ones not None).

    :param difficulty: a key of :data:`DIFFICULTY_PRESETS`, or None (no preset).
    :param given: the explicit arguments; None means "not given".
    :return: the merged arguments, without None values.
    """
    preset = {} if difficulty is None else DIFFICULTY_PRESETS[check_choice("difficulty", difficulty, DIFFICULTY_PRESETS)]
    return {**preset, **{key: value for key, value in given.items() if value is not None}}
