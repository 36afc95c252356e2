"""Pixel environments with distractor backgrounds: dm-control (:mod:`sb3_dbc.envs.dmc`) and highway driving
(:mod:`sb3_dbc.envs.highway`); task-irrelevant state dimensions (:mod:`sb3_dbc.envs.state_distractors`). The
distractor kinds are listed in :mod:`sb3_dbc.envs.distractor_registry`; every
``sb3_dbc/...`` Gymnasium id is registered by :mod:`sb3_dbc.envs.registration` when this package is imported.
"""

from sb3_dbc.envs.distractor_registry import DISTRACTOR_KINDS, DISTRACTORS, DistractorKind, DistractorSpec
from sb3_dbc.envs.distractors import DEFAULT_PHOTOS, BackgroundSource, IdealGasBackground, PhotoPanBackground
from sb3_dbc.envs.dmc import PLANET_ACTION_REPEAT, make_dmc_env
from sb3_dbc.envs.highway import make_highway_env
from sb3_dbc.envs.registration import (
    HIGHWAY_ENV_ID,
    env_id,
    register_dmc_envs,
    register_env_ids,
    register_highway_envs,
)
from sb3_dbc.envs.scene_axes import DIFFICULTY_PRESETS, CameraDistraction, ColorDistraction, SceneAxesSpec
from sb3_dbc.envs.state_distractors import STATE_DISTRACTOR_KINDS, StateDistractorWrapper
from sb3_dbc.envs.video import (
    BUNDLED_CLIPS,
    DEFAULT_CLIPS,
    HELD_OUT_CLIPS,
    TRAIN_CLIPS,
    VIDEO_EXTENSIONS,
    VideoBackground,
    bundled_clip_files,
    find_video_files,
    split_video_files,
)
from sb3_dbc.envs.visualize import frame_strip, save_frame_strip
from sb3_dbc.envs.wrappers import ActionRepeat, ChannelFrameStack, DmcPixelObservation, FlattenDmcState

register_env_ids()  # does not import highway-env (an optional dependency)

__all__ = [
    "BUNDLED_CLIPS",
    "DEFAULT_CLIPS",
    "DEFAULT_PHOTOS",
    "DIFFICULTY_PRESETS",
    "DISTRACTORS",
    "DISTRACTOR_KINDS",
    "HELD_OUT_CLIPS",
    "HIGHWAY_ENV_ID",
    "PLANET_ACTION_REPEAT",
    "STATE_DISTRACTOR_KINDS",
    "TRAIN_CLIPS",
    "VIDEO_EXTENSIONS",
    "ActionRepeat",
    "BackgroundSource",
    "CameraDistraction",
    "ChannelFrameStack",
    "ColorDistraction",
    "DistractorKind",
    "DistractorSpec",
    "DmcPixelObservation",
    "FlattenDmcState",
    "IdealGasBackground",
    "PhotoPanBackground",
    "SceneAxesSpec",
    "StateDistractorWrapper",
    "VideoBackground",
    "bundled_clip_files",
    "env_id",
    "find_video_files",
    "frame_strip",
    "make_dmc_env",
    "make_highway_env",
    "register_dmc_envs",
    "register_env_ids",
    "register_highway_envs",
    "save_frame_strip",
    "split_video_files",
]
