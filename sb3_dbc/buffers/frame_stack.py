"""SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` for frame-stacked pixel observations, storing one
frame per transition (see :mod:`sb3_dbc.buffers`)."""

import warnings
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dbc.buffers.layout import _as_positive_int, _frame_stack_layout

try:
    # Same optional memory check as SB3's ReplayBuffer.
    import psutil
except ImportError:  # pragma: no cover
    psutil = None

# The episode-start table starts with room for one start stack per this many steps (per env) and doubles when
# episodes turn out shorter. dm-control episodes are 1000 / action_repeat = 125..500 steps, so it rarely grows.
_INITIAL_STEPS_PER_EPISODE_START = 100


class FrameStackReplayBuffer(ReplayBuffer):
    """Replay buffer for channel-first frame-stacked observations that stores each frame once.

    Drop-in replacement for SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` (pass it as
    ``replay_buffer_class``): for the same ``add()`` calls, :meth:`sample` and :meth:`_get_samples` return identical
    tensors, including SB3's random draw of env indices, so the same random state gives the same batch. Timeout
    handling is kept (a truncated transition is not terminal). Saves and loads through SB3's
    ``save_replay_buffer``/``load_replay_buffer``.

    Observations must be ``(frame_stack * frame_channels, height, width)`` stacks with frames concatenated along the
    channels, oldest first and newest last. Storage:

    - a ring of frames, one per ``add()`` and env (the newest frame of ``next_obs``), ``buffer_size + frame_stack``
      long so that the oldest stored transition can still rebuild its stack from earlier frames;
    - one full stack for each episode start (the first ``obs`` of an episode, after a reset or whenever ``obs`` is not
      the previous ``next_obs`` of that env), referenced by the first ``frame_stack`` transitions of that episode
      and reclaimed when they are overwritten.

    About ``1 + frame_stack / episode_length`` frames per transition: at 9x84x84 with 500-step episodes, 21.9 KB
    allocated (21.4 KB touched) instead of SB3's 127 KB, so a capacity of 1e6 takes 21.9 GB instead of 127 GB (see
    ``nbytes``, ``bytes_per_transition`` and ``benchmarks/buffer.py``). The start-stack table starts with room for
    one episode per 100 steps and doubles (one copy of the table) when episodes are shorter, never dropping data;
    the worst case, episodes of a single step, stores ``frame_stack + 1`` frames per transition, still less than
    SB3's ``2 * frame_stack``.

    Each ``add()`` checks that the older frames of ``next_obs`` are the newer frames of ``obs``
    (``next_obs[:-frame_channels] == obs[frame_channels:]``) and raises a ``ValueError`` otherwise.

    :param buffer_size: Max number of transitions (shared between the envs, as in SB3)
    :param observation_space: Observation space, a ``Box`` of shape ``(frame_stack * frame_channels, height, width)``
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Must be ``False``: SB3's memory optimisation (obs and next_obs sharing one array)
        is superseded by storing each frame once, and would drop timeout handling
    :param handle_timeout_termination: Handle timeout termination (due to time limit) separately and treat the task
        as infinite horizon task (as in SB3)
    :param frame_stack: Number of stacked frames; ``None`` infers ``channels // frame_channels``
    :param frame_channels: Channels per frame (3 for RGB, 1 for grayscale)
    """

    frames: np.ndarray
    start_frames: np.ndarray

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        frame_stack: int | None = None,
        frame_channels: int = 3,
    ):
        if optimize_memory_usage:
            raise ValueError(
                "FrameStackReplayBuffer does not support optimize_memory_usage=True: it already stores each frame once "
                "(about 1/frame_stack of what SB3's optimize_memory_usage keeps) and keeps timeout handling, which "
                "optimize_memory_usage cannot. Leave optimize_memory_usage=False."
            )
        buffer_size = _as_positive_int(buffer_size, "buffer_size")
        n_envs = _as_positive_int(n_envs, "n_envs")
        self.frame_stack, self.frame_channels = _frame_stack_layout(observation_space, frame_stack, frame_channels)
        # ReplayBuffer.__init__ would allocate the two full observation arrays this class exists to avoid.
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.frame_shape = (self.frame_channels, *self.obs_shape[1:])
        dtype = observation_space.dtype

        self.actions = np.zeros(
            (self.buffer_size, self.n_envs, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype)
        )
        self.rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.dones = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.timeouts = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

        # Ring of newest next_obs frames, one row per add() call. The oldest stored transition rebuilds its obs from
        # the frame_stack frames before it, so the ring keeps frame_stack more rows than there are positions.
        self.ring_size = self.buffer_size + self.frame_stack
        self.frames = np.zeros((self.ring_size, self.n_envs, *self.frame_shape), dtype=dtype)
        # Per position: ring row holding the newest frame of next_obs.
        self.ring_rows = np.zeros(self.buffer_size, dtype=np.int64)
        # Per transition: steps since its episode start, capped at frame_stack (from there on the whole obs stack is
        # in the ring), and the start-stack slot it reads its oldest frames from (-1 when it needs none).
        self.steps_since_start = np.zeros((self.buffer_size, self.n_envs), dtype=np.int32)
        self.start_slots = np.full((self.buffer_size, self.n_envs), -1, dtype=np.int32)

        # Episode-start stacks, with reference counts (number of stored transitions reading each slot) and a LIFO
        # free list, so that freed slots are reused first and touched memory stays close to the live count.
        self._max_start_slots = self.n_envs * (self.buffer_size + 1)
        capacity = min(self.n_envs * (self.buffer_size // _INITIAL_STEPS_PER_EPISODE_START + 2), self._max_start_slots)
        self.start_frames = np.zeros((capacity, self.frame_stack, *self.frame_shape), dtype=dtype)
        self.start_refs = np.zeros(capacity, dtype=np.int32)
        self._free_slots = np.arange(capacity - 1, -1, -1, dtype=np.int32)
        self._num_free = capacity

        # The previous next_obs of each env: an obs equal to it continues that env's episode.
        self._last_next_obs = np.zeros((self.n_envs, *self.obs_shape), dtype=dtype)
        self._reset_episode_state()

        if psutil is not None and self.nbytes > psutil.virtual_memory().available:
            warnings.warn(
                "This system does not have apparently enough memory to store the complete replay buffer "
                f"{self.nbytes / 1e9:.2f}GB > {psutil.virtual_memory().available / 1e9:.2f}GB"
            )

    def _reset_episode_state(self) -> None:
        self._num_adds = 0
        self._has_last = np.zeros(self.n_envs, dtype=bool)
        # Per env: start-stack slot and steps since start (capped at frame_stack) of the latest transition.
        self._episode_slot = np.full(self.n_envs, -1, dtype=np.int64)
        self._episode_steps = np.zeros(self.n_envs, dtype=np.int64)

    def reset(self) -> None:
        """Empty the buffer (as SB3's ``reset``), including the episode-start table."""
        super().reset()
        self.start_refs[:] = 0
        self.start_slots[:] = -1
        self._free_slots[:] = np.arange(len(self.start_refs) - 1, -1, -1)
        self._num_free = len(self.start_refs)
        self._reset_episode_state()

    @property
    def observations(self) -> np.ndarray:
        raise AttributeError(
            "FrameStackReplayBuffer stores each frame once and keeps no `observations` array; use sample() or "
            "_get_samples() to get observation stacks"
        )

    @property
    def next_observations(self) -> np.ndarray:
        raise AttributeError(
            "FrameStackReplayBuffer stores each frame once and keeps no `next_observations` array; use sample() or "
            "_get_samples() to get observation stacks"
        )

    @property
    def nbytes(self) -> int:
        """Bytes allocated by all the arrays of this buffer (frames, start stacks, actions, rewards, flags, indices)."""
        return sum(value.nbytes for value in vars(self).values() if isinstance(value, np.ndarray))

    @property
    def bytes_per_transition(self) -> float:
        """Allocated bytes divided by the capacity in transitions (``buffer_size * n_envs``)."""
        return self.nbytes / (self.buffer_size * self.n_envs)

    @property
    def start_slots_in_use(self) -> int:
        """Number of episode-start stacks currently referenced by stored transitions."""
        return int(np.count_nonzero(self.start_refs))

    def _allocate_start_slot(self) -> int:
        if self._num_free == 0:
            # Episodes are shorter than the initial guess: double the table (copying it once), never drop data.
            old = len(self.start_refs)
            new = min(2 * old, self._max_start_slots)
            if new == old:  # pragma: no cover (cannot happen: each stored transition holds at most one slot)
                raise RuntimeError(f"FrameStackReplayBuffer: all {old} episode-start slots are in use")
            start_frames = np.zeros((new, *self.start_frames.shape[1:]), dtype=self.start_frames.dtype)
            start_frames[:old] = self.start_frames
            self.start_frames = start_frames
            self.start_refs = np.concatenate([self.start_refs, np.zeros(new - old, dtype=self.start_refs.dtype)])
            self._free_slots = np.arange(new - 1, -1, -1, dtype=np.int32)
            self._num_free = new - old
        self._num_free -= 1
        return int(self._free_slots[self._num_free])

    def _release_start_slot(self, slot: int) -> None:
        self.start_refs[slot] -= 1
        if self.start_refs[slot] == 0:
            self._free_slots[self._num_free] = slot
            self._num_free += 1

    def _check_stacks(self, obs: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        expected = (self.n_envs, *self.obs_shape)
        arrays = []
        for name, value in (("obs", obs), ("next_obs", next_obs)):
            value = np.asarray(value)
            if value.shape != expected:
                if value.size != np.prod(expected):
                    raise ValueError(f"{name} has shape {value.shape}, expected (n_envs, *obs_shape) = {expected}")
                value = value.reshape(expected)
            arrays.append(value)
        obs, next_obs = arrays
        channels = self.frame_channels
        if self.frame_stack > 1:
            shifted = (next_obs[:, :-channels] == obs[:, channels:]).reshape(self.n_envs, -1).all(axis=1)
            if not shifted.all():
                env_index = int(np.flatnonzero(~shifted)[0])
                raise ValueError(
                    "The observation does not look like a frame stack of "
                    f"frame_stack={self.frame_stack} frames x frame_channels={channels} channels (oldest first, newest "
                    f"last): in env {env_index}, next_obs[:-{channels}] != obs[{channels}:] (the older frames of next_obs "
                    "must be the newer frames of obs). Check frame_stack/frame_channels and the stacking order."
                )
        return obs, next_obs

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # Validate before touching any state, so a refused transition leaves the buffer consistent.
        obs, next_obs = self._check_stacks(obs, next_obs)
        continues = self._has_last & (obs == self._last_next_obs).reshape(self.n_envs, -1).all(axis=1)

        k = self.frame_stack
        pos = self.pos
        old_slots = self.start_slots[pos].copy() if self.full else None
        for env_index in range(self.n_envs):
            if continues[env_index]:
                steps = min(self._episode_steps[env_index] + 1, k)
            else:
                # Episode start (after a reset, or obs is not the previous next_obs): keep its whole stack once.
                self._episode_slot[env_index] = self._allocate_start_slot()
                self.start_frames[self._episode_slot[env_index]] = obs[env_index].reshape(k, *self.frame_shape)
                steps = 0
            self._episode_steps[env_index] = steps
            self.steps_since_start[pos, env_index] = steps
            if steps < k:
                slot = int(self._episode_slot[env_index])
                self.start_refs[slot] += 1
                self.start_slots[pos, env_index] = slot
            else:
                self.start_slots[pos, env_index] = -1
        # Release the overwritten transitions' references after taking the new ones: with buffer_size 1 the
        # overwritten transition and the new one can share an episode start.
        if old_slots is not None:
            for slot in old_slots[old_slots >= 0]:
                self._release_start_slot(int(slot))

        ring_row = self._num_adds % self.ring_size
        self.frames[ring_row] = next_obs[:, -self.frame_channels :]
        self.ring_rows[pos] = ring_row
        self._last_next_obs[:] = next_obs
        self._has_last[:] = True
        self._num_adds += 1

        self.actions[pos] = np.array(action).reshape((self.n_envs, self.action_dim))
        self.rewards[pos] = np.array(reward)
        self.dones[pos] = np.array(done)
        if self.handle_timeout_termination:
            self.timeouts[pos] = np.array([info.get("TimeLimit.truncated", False) for info in infos])

        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def _rebuild_stacks(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rebuild the obs and next_obs stacks of the given transitions.

        :param batch_inds: positions, shape (batch,)
        :param env_indices: env of each position, shape (batch,)
        :return: obs and next_obs, new arrays of shape (batch, frame_stack * frame_channels, height, width)
        """
        k, batch = self.frame_stack, len(batch_inds)
        # Frame j of obs (j = 0 oldest) is ring row (next-frame row - k + j); next_obs is the same window one row
        # later. Rows index the flattened (ring row, env) pairs.
        window = self.ring_rows[batch_inds][:, None] + np.arange(-k, 1)
        rows = (window % self.ring_size) * self.n_envs + env_indices[:, None]
        ring = self.frames.reshape(self.ring_size * self.n_envs, *self.frame_shape)
        obs = np.empty((batch, k, *self.frame_shape), dtype=self.frames.dtype)
        next_obs = np.empty_like(obs)
        # One single-threaded gather per stack, written in place. (torch.index_select is faster on an idle
        # multi-core machine but stalls badly when the cores are shared; numpy is steady and beats SB3's two copies.)
        # mode="clip" skips the buffering that mode="raise" does with out=; rows are in range by construction.
        np.take(ring, rows[:, :k].ravel(), axis=0, out=obs.reshape(batch * k, *self.frame_shape), mode="clip")
        np.take(ring, rows[:, 1:].ravel(), axis=0, out=next_obs.reshape(batch * k, *self.frame_shape), mode="clip")

        # Frames from before the episode start come from its start stack: obs frame j of a transition s steps after
        # the start is start frame s + j while s + j < k; next_obs frame j is obs frame j + 1.
        steps = self.steps_since_start[batch_inds, env_indices]
        near_start = np.flatnonzero(steps < k)
        if near_start.size:
            slots = self.start_slots[batch_inds[near_start], env_indices[near_start]]
            for stack, shift in ((obs, 0), (next_obs, 1)):
                frame_in_start = steps[near_start, None] + np.arange(k) + shift
                which, frame = np.nonzero(frame_in_start < k)
                stack[near_start[which], frame] = self.start_frames[slots[which], frame_in_start[which, frame]]
        shape = (batch, *self.obs_shape)
        return obs.reshape(shape), next_obs.reshape(shape)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        batch_inds = np.asarray(batch_inds, dtype=np.int64)
        if batch_inds.ndim != 1:
            raise ValueError(f"batch_inds must be a 1-D array of positions, got shape {batch_inds.shape}")
        if batch_inds.size and (batch_inds.min() < 0 or batch_inds.max() >= self.size()):
            raise ValueError(
                f"batch_inds must be stored positions in [0, {self.size()}), got values in "
                f"[{batch_inds.min()}, {batch_inds.max()}]"
            )
        # Same draw as ReplayBuffer._get_samples, so that the same random state gives the same batch.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs, next_obs = self._rebuild_stacks(batch_inds, env_indices)
        return ReplayBufferSamples(
            # Freshly gathered arrays: no copy needed (a no-op on CPU, one transfer otherwise).
            observations=self.to_torch(self._normalize_obs(obs, env), copy=False),  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_indices, :]),
            next_observations=self.to_torch(self._normalize_obs(next_obs, env), copy=False),  # type: ignore[arg-type]
            # Only use dones that are not due to timeouts.
            dones=self.to_torch(
                (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1)
            ),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
        )

    #: Arrays indexed by position (first axis ``buffer_size``), and the value of their unused rows.
    _POSITION_ARRAYS = {
        "actions": 0,
        "rewards": 0,
        "dones": 0,
        "timeouts": 0,
        "ring_rows": 0,
        "steps_since_start": 0,
        "start_slots": -1,
    }

    def __getstate__(self) -> dict[str, Any]:
        # The start-stack table is allocated lazily with spare room; pickle only the slots in use. A buffer that is
        # not full yet pickles only its filled rows (a checkpoint early in a 1e6-transition run writes what it
        # holds, not the capacity): the ring's rows [0, pos) are the frames added so far.
        state = self.__dict__.copy()
        used = np.flatnonzero(self.start_refs)
        state["start_frames"] = self.start_frames[: used[-1] + 1 if used.size else 0]
        state["_start_capacity"] = len(self.start_refs)
        if not self.full and self._num_adds == self.pos:
            for name in (*self._POSITION_ARRAYS, "frames"):
                state[name] = state[name][: self.pos]
            state["_trimmed_rows"] = True
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        capacity = state.pop("_start_capacity")
        saved = state["start_frames"]
        start_frames = np.zeros((capacity, *saved.shape[1:]), dtype=saved.dtype)
        start_frames[: len(saved)] = saved
        state["start_frames"] = start_frames
        if state.pop("_trimmed_rows", False):
            sizes = {name: state["buffer_size"] for name in self._POSITION_ARRAYS}
            for name, rows in {**sizes, "frames": state["ring_size"]}.items():
                saved = state[name]
                fill = self._POSITION_ARRAYS.get(name, 0)
                full = (
                    np.full((rows, *saved.shape[1:]), fill, dtype=saved.dtype)
                    if fill
                    else np.zeros((rows, *saved.shape[1:]), dtype=saved.dtype)
                )
                full[: len(saved)] = saved
                state[name] = full
        self.__dict__.update(state)
