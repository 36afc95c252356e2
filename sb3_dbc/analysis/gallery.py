"""A PNG grid of observations for each distractor setting: one row per setting, the same agent motion in each.

:data:`GALLERY_SETTINGS` has a row per background distractor kind; :data:`AXIS_GALLERY_SETTINGS` a row per
colour / camera axis at the Distracting Control Suite's easy and hard scales and per difficulty preset (pass
``settings=list(AXIS_GALLERY_SETTINGS)``, or mix names of both).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_dbc.common.checks import check_int
from sb3_dbc.envs.difficulty import DCS_SCALES, DIFFICULTY_PRESETS
from sb3_dbc.envs.distractor_registry import DISTRACTOR_KINDS


def _preset_settings() -> dict[str, dict[str, Any]]:
    # One row per distractor kind, or one per background region where the kind names several ("video, sky").
    settings: dict[str, dict[str, Any]] = {}
    for name, kind in DISTRACTOR_KINDS.items():
        if len(kind.gallery_regions) <= 1:
            settings[name] = {"distractor": name}
        else:
            for region in kind.gallery_regions:
                settings[f"{name}, {region}"] = {"distractor": name, "background": region}
    return settings


#: The default rows of :func:`distractor_gallery`: label -> :func:`sb3_dbc.make_dmc_env` keyword arguments, from
#: the distractor registry (:data:`~sb3_dbc.envs.distractor_registry.DISTRACTOR_KINDS`).
GALLERY_SETTINGS: dict[str, dict[str, Any]] = _preset_settings()


def _axis_settings() -> dict[str, dict[str, Any]]:
    settings: dict[str, dict[str, Any]] = {"stock": {}}
    for axis in ("color", "camera"):
        for level in ("easy", "hard"):
            settings[f"{axis} {level}"] = {f"{axis}_scale": DCS_SCALES[level]}
    for level in ("easy", "hard"):
        # The presets' background alone: the level's video count behind the suite's ground-plane alpha.
        preset = DIFFICULTY_PRESETS[level]
        settings[f"background {level}"] = {
            key: preset[key] for key in ("distractor", "video_count", "floor_alpha", "background_dynamic")
        }
    settings.update({f"preset {name}": {"difficulty": name} for name in DIFFICULTY_PRESETS})
    return settings


#: Rows for the three axes: the stock scene, colour and camera alone at the DCS "easy" and "hard" scales (0.1, 0.3),
#: the DCS background alone at "easy" and "hard" (4 videos or all of them, the suite's floor alpha, one frame per
#: episode), and every ``difficulty`` preset (:data:`~sb3_dbc.envs.difficulty.DIFFICULTY_PRESETS`).
AXIS_GALLERY_SETTINGS: dict[str, dict[str, Any]] = _axis_settings()


def _resolve_settings(settings: Mapping[str, Mapping[str, Any]] | Sequence[str] | None) -> dict[str, dict[str, Any]]:
    if settings is None:
        return {label: dict(kwargs) for label, kwargs in GALLERY_SETTINGS.items()}
    if isinstance(settings, Mapping):
        resolved = {}
        for label, kwargs in settings.items():
            if not isinstance(kwargs, Mapping):
                raise TypeError(f"settings[{label!r}] must be a dict of make_dmc_env keyword arguments, got {kwargs!r}.")
            resolved[str(label)] = dict(kwargs)
        if not resolved:
            raise ValueError("settings is empty: give at least one row.")
        return resolved
    if isinstance(settings, str) or not isinstance(settings, Sequence):
        raise TypeError(f"settings must be a dict (label -> make_dmc_env kwargs) or a list of preset names, got {settings!r}.")
    presets = {**GALLERY_SETTINGS, **AXIS_GALLERY_SETTINGS}
    unknown = [name for name in settings if name not in presets]
    if unknown or not settings:
        raise ValueError(f"Unknown gallery settings {unknown}; presets: {', '.join(repr(name) for name in presets)}.")
    return {name: dict(presets[name]) for name in settings}


def distractor_gallery(
    domain: str,
    task: str,
    settings: Mapping[str, Mapping[str, Any]] | Sequence[str] | None = None,
    path: str | os.PathLike = "gallery.png",
    n_frames: int = 5,
    *,
    steps_between: int = 10,
    seed: int = 0,
    title: str | None = None,
    **env_kwargs: Any,
) -> Path:
    """Save a grid of observations: one row per distractor setting, one column per time step.

    Every row replays the same seeded random actions from the same seeded start, so the agent poses match across
    rows and only the backgrounds differ. Each cell shows the newest frame of the observation stack.

    :param domain: dm-control domain, e.g. "cheetah".
    :param task: its task, e.g. "run".
    :param settings: the rows: a dict ``label -> make_dmc_env kwargs`` (e.g. ``{"held-out videos": {"distractor":
        "video", "video_files": eval_files}}``) or preset names of :data:`GALLERY_SETTINGS` or
        :data:`AXIS_GALLERY_SETTINGS` (default: all of :data:`GALLERY_SETTINGS`: none, ideal_gas, video behind the
        sky, video behind the sky and the floor).
    :param path: PNG file to write.
    :param n_frames: columns (>= 1).
    :param steps_between: agent steps between columns (>= 1).
    :param seed: env seed (physics, distractor) and seed of the random actions.
    :param title: figure title (default: the task).
    :param env_kwargs: keyword arguments of :func:`sb3_dbc.make_dmc_env` shared by all rows (``image_size``, ...);
        a setting's own keys take precedence.
    :return: the PNG path.
    """
    from sb3_dbc.envs.dmc import make_dmc_env
    from sb3_dbc.plotting import save_observation_rows

    n_frames = check_int("n_frames", n_frames, 1)
    steps_between = check_int("steps_between", steps_between, 1)
    rows = []
    for label, kwargs in _resolve_settings(settings).items():
        env = make_dmc_env(domain, task, seed=seed, **{**env_kwargs, **kwargs})
        try:
            env.action_space.seed(seed)
            obs, _ = env.reset(seed=seed)
            observations = [obs]
            while len(observations) < n_frames:
                for _ in range(steps_between):
                    obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
                    if terminated or truncated:
                        obs, _ = env.reset()
                observations.append(obs)
            frame_channels = int(env.get_wrapper_attr("frame_channels"))
        finally:
            env.close()
        rows.append((label, np.stack(observations)))
    return save_observation_rows(
        rows,
        path,
        frame_labels=[f"step {i * steps_between}" for i in range(n_frames)],
        title=title if title is not None else f"{domain}-{task}: one row per distractor setting",
        frame_channels=frame_channels,
    )
