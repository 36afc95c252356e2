"""The layout of a frame-stacked observation: the checks of a channel-first frame stack both buffers run, the frame
key of a Dict space, and :func:`frame_stack_from_env`, which reads the frame stack off one of our envs."""

import numbers
import warnings
from typing import Any

import gymnasium as gym
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv


def _as_positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _frame_stack_layout(observation_space: spaces.Space, frame_stack: int | None, frame_channels: int) -> tuple[int, int]:
    """Check that ``observation_space`` can hold a channel-first frame stack and return ``(frame_stack, frame_channels)``.

    :param observation_space: the observation space the buffer will store
    :param frame_stack: declared number of stacked frames, or ``None`` to infer it from the channel count
    :param frame_channels: channels per frame (3 for RGB, 1 for grayscale)
    :return: the checked ``(frame_stack, frame_channels)``
    """
    if not isinstance(observation_space, spaces.Box):
        raise TypeError(
            "FrameStackReplayBuffer needs a Box observation space of shape (frame_stack * frame_channels, height, width), "
            f"got {observation_space!r}"
        )
    shape = observation_space.shape
    if len(shape) != 3:
        raise ValueError(
            "FrameStackReplayBuffer needs a channel-first image observation space of shape "
            f"(frame_stack * frame_channels, height, width), got shape {shape} in {observation_space!r}"
        )
    frame_channels = _as_positive_int(frame_channels, "frame_channels")
    channels = shape[0]
    if frame_stack is None:
        if channels % frame_channels != 0:
            raise ValueError(
                f"Cannot split {channels} observation channels (shape {shape}) into frames of frame_channels={frame_channels} "
                "channels: pass the right frame_channels (3 for RGB, 1 for grayscale)"
            )
        return channels // frame_channels, frame_channels
    frame_stack = _as_positive_int(frame_stack, "frame_stack")
    if frame_stack * frame_channels != channels:
        raise ValueError(
            f"frame_stack={frame_stack} x frame_channels={frame_channels} = {frame_stack * frame_channels} channels does not "
            f"match the {channels} channels of the observation space (shape {shape})"
        )
    return frame_stack, frame_channels


def frame_stack_from_env(env: gym.Env | VecEnv, key: str | None = None) -> tuple[int, int] | None:
    """Detect a channel-concatenated frame stack from our environments (``sb3_dbc.make_dmc_env``).

    Our frame-stack wrapper exposes ``num_stack`` and ``frame_channels``; this reads them through
    ``VecEnv.has_attr/get_attr`` or ``gymnasium.Env.get_wrapper_attr`` and checks them against the observation space.
    DBCSAC uses it to pick :class:`FrameStackReplayBuffer` by default.

    :param env: a Gymnasium environment or an SB3 VecEnv
    :param key: for Dict observations, the key that holds the frame stack (``make_dmc_env(proprio=True)``:
        ``"pixels"``)
    :return: ``(frame_stack, frame_channels)``, or ``None`` when the environment is not such a frame stack (a warning
        says why when it declares the attributes but its observation space does not match them, e.g. under
        ``VecFrameStack``)
    """
    if isinstance(env, VecEnv):
        if not (env.has_attr("num_stack") and env.has_attr("frame_channels")):
            return None
        num_stack = env.get_attr("num_stack", indices=[0])[0]
        frame_channels = env.get_attr("frame_channels", indices=[0])[0]
    elif isinstance(env, gym.Env):
        try:
            num_stack = env.get_wrapper_attr("num_stack")
            frame_channels = env.get_wrapper_attr("frame_channels")
        except AttributeError:
            return None
    else:
        raise TypeError(f"env must be a gymnasium.Env or a stable_baselines3 VecEnv, got {type(env).__name__}")
    space = env.observation_space
    if key is not None:
        space = space[key] if isinstance(space, spaces.Dict) and key in space.spaces else None
    try:
        layout = _frame_stack_layout(space, num_stack, frame_channels)
    except (TypeError, ValueError) as error:
        # Something stacked or reshaped the observations again on top of our wrapper: the stored observation is no
        # longer the plain frame stack, so the generic ReplayBuffer is the right choice.
        warnings.warn(
            f"The environment declares num_stack={num_stack!r}, frame_channels={frame_channels!r} but its observation "
            f"space is not that frame stack ({error}); not using FrameStackReplayBuffer"
        )
        return None
    return layout


def _frame_key(observation_space: spaces.Dict, frame_key: str | None) -> str:
    """The key of the frame stack: ``frame_key`` if it is one of the space's (3-d Box) keys, else the only 3-d key."""
    stacked = [key for key, sub in observation_space.spaces.items() if isinstance(sub, spaces.Box) and len(sub.shape) == 3]
    if frame_key is None:
        if len(stacked) != 1:
            raise ValueError(
                f"DictFrameStackReplayBuffer needs frame_key= (the key of the frame stack) when the Dict has "
                f"{len(stacked)} image keys ({', '.join(map(repr, stacked)) or 'none'})"
            )
        return stacked[0]
    if frame_key not in stacked:
        raise ValueError(
            f"frame_key={frame_key!r} is not an image key of the observation space; accepted: "
            f"{', '.join(map(repr, stacked)) or 'none (no (channels, height, width) Box key)'}"
        )
    return frame_key
