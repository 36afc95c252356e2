"""A replay buffer for frame-stacked pixel observations that stores each rendered frame once.

SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` keeps ``obs`` and ``next_obs`` stacks for every
transition: with 9x84x84 uint8 observations (3 RGB frames) that is 127 KB per transition, six copies of each
rendered frame. :class:`FrameStackReplayBuffer` keeps one frame per transition (the newest frame of ``next_obs``)
plus the full stack at each episode start, and rebuilds both stacks when sampling. It returns exactly what SB3's
``ReplayBuffer`` returns for the same stored transitions, indices and random state.

The buffers, one module each: :mod:`.frame_stack` (:class:`FrameStackReplayBuffer`), :mod:`.dict_frame_stack`
(:class:`DictFrameStackReplayBuffer`, for Dict observations), and the layout checks both use and
:func:`frame_stack_from_env`, which reads the frame stack off an env (:mod:`.layout`).
"""

from sb3_dbc.buffers.dict_frame_stack import DictFrameStackReplayBuffer
from sb3_dbc.buffers.frame_stack import FrameStackReplayBuffer
from sb3_dbc.buffers.layout import frame_stack_from_env

# Pickles (a model zip's replay_buffer_class, a checkpoint's replay_buffer.pkl) name the classes by this path, the
# one they had when they were defined in this module: older files load, and new ones are written as before.
for _cls in (FrameStackReplayBuffer, DictFrameStackReplayBuffer):
    _cls.__module__ = __name__
del _cls

__all__ = ["DictFrameStackReplayBuffer", "FrameStackReplayBuffer", "frame_stack_from_env"]
