"""SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` for Dict observations with one frame-stacked
key, stored a frame at a time by a :class:`~sb3_dbc.buffers.FrameStackReplayBuffer` (see :mod:`sb3_dbc.buffers`)."""

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dbc.buffers.frame_stack import FrameStackReplayBuffer
from sb3_dbc.buffers.layout import _frame_key


class DictFrameStackReplayBuffer(DictReplayBuffer):
    """:class:`FrameStackReplayBuffer` for Dict observations: one key's frame stack stored a frame at a time (e.g.
    ``"pixels"`` of ``make_dmc_env(proprio=True)``), every other key stored as SB3's ``DictReplayBuffer`` does.

    Drop-in replacement for SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer`: for the same ``add()``
    calls and random state, :meth:`sample` returns identical tensors (the same draw of positions and env indices).
    At 9x84x84 pixels plus a 17-d state, about 22 KB per transition instead of DictReplayBuffer's 127 KB.

    :param buffer_size: Max number of transitions (shared between the envs, as in SB3)
    :param observation_space: a Dict space; ``frame_key`` holds ``(frame_stack * frame_channels, height, width)``
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Must be ``False`` (as for :class:`FrameStackReplayBuffer`)
    :param handle_timeout_termination: Handle timeout termination separately (as in SB3)
    :param frame_key: the key of the frame stack (``None``: the only image key of the space)
    :param frame_stack: Number of stacked frames; ``None`` infers ``channels // frame_channels``
    :param frame_channels: Channels per frame (3 for RGB, 1 for grayscale)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        frame_key: str | None = None,
        frame_stack: int | None = None,
        frame_channels: int = 3,
    ):
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(f"DictFrameStackReplayBuffer needs a Dict observation space, got {observation_space!r}")
        self.frame_key = _frame_key(observation_space, frame_key)
        # The frame key's buffer also keeps the actions, rewards and flags, and its position is this buffer's.
        self.frame_buffer = FrameStackReplayBuffer(
            buffer_size,
            observation_space[self.frame_key],
            action_space,
            device,
            n_envs,
            optimize_memory_usage,
            handle_timeout_termination,
            frame_stack,
            frame_channels,
        )
        # DictReplayBuffer.__init__ would allocate the full obs and next_obs arrays of the frame key.
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = self.frame_buffer.buffer_size
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.other_keys = [key for key in observation_space.spaces if key != self.frame_key]
        self.other_observations = {key: self._empty(key) for key in self.other_keys}
        self.other_next_observations = {key: self._empty(key) for key in self.other_keys}

    def _empty(self, key: str) -> np.ndarray:
        shape = (self.buffer_size, self.n_envs, *self.obs_shape[key])  # type: ignore[index]
        return np.zeros(shape, dtype=self.observation_space[key].dtype)  # type: ignore[index]

    # The transition arrays live in the frame buffer (one copy).
    actions = property(lambda self: self.frame_buffer.actions)
    rewards = property(lambda self: self.frame_buffer.rewards)
    dones = property(lambda self: self.frame_buffer.dones)
    timeouts = property(lambda self: self.frame_buffer.timeouts)

    @property
    def observations(self) -> dict[str, np.ndarray]:
        raise AttributeError(
            f"DictFrameStackReplayBuffer stores the {self.frame_key!r} frames once and keeps no `observations` dict; "
            "use sample() or _get_samples()"
        )

    @property
    def next_observations(self) -> dict[str, np.ndarray]:
        raise AttributeError(
            f"DictFrameStackReplayBuffer stores the {self.frame_key!r} frames once and keeps no `next_observations` "
            "dict; use sample() or _get_samples()"
        )

    @property
    def nbytes(self) -> int:
        """Bytes allocated by all the arrays of this buffer (the frame buffer's and the other keys')."""
        others = sum(a.nbytes for arrays in (self.other_observations, self.other_next_observations) for a in arrays.values())
        return self.frame_buffer.nbytes + others

    @property
    def bytes_per_transition(self) -> float:
        """Allocated bytes divided by the capacity in transitions (``buffer_size * n_envs``)."""
        return self.nbytes / (self.buffer_size * self.n_envs)

    def reset(self) -> None:
        """Empty the buffer (as SB3's ``reset``)."""
        self.frame_buffer.reset()
        BaseBuffer.reset(self)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        pos = self.pos
        # The frame buffer validates the stacks first and raises before anything is stored.
        self.frame_buffer.add(obs[self.frame_key], next_obs[self.frame_key], action, reward, done, infos)
        for key in self.other_keys:
            self.other_observations[key][pos] = np.array(obs[key]).reshape(self.other_observations[key].shape[1:])
            self.other_next_observations[key][pos] = np.array(next_obs[key]).reshape(
                self.other_next_observations[key].shape[1:]
            )
        self.pos, self.full = self.frame_buffer.pos, self.frame_buffer.full

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> DictReplayBufferSamples:
        batch_inds = np.asarray(batch_inds, dtype=np.int64)
        # Same draw as DictReplayBuffer._get_samples, so that the same random state gives the same batch.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        stacks = self.frame_buffer._rebuild_stacks(batch_inds, env_indices)
        samples = []
        for stack, others in zip(stacks, (self.other_observations, self.other_next_observations), strict=True):
            values = {key: others[key][batch_inds, env_indices] for key in self.other_keys}
            values[self.frame_key] = stack
            ordered = {key: values[key] for key in self.observation_space.spaces}  # type: ignore[attr-defined]
            samples.append({key: self.to_torch(value) for key, value in self._normalize_obs(ordered, env).items()})
        done = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        return DictReplayBufferSamples(
            observations=samples[0],
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations=samples[1],
            dones=self.to_torch(done).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
        )
