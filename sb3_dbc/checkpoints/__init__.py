"""Resumable checkpoints: everything a killed training run needs to continue where it stopped.

A checkpoint is one folder ``<folder>/step_<N>/`` holding

- ``model.zip``: the model with every optimizer state and the update counter (``_n_updates``), ``num_timesteps``
  and ``_episode_num`` (``save()``);
- ``replay_buffer.pkl``: the replay buffer (``save_replay_buffer()``; a :class:`~sb3_dbc.FrameStackReplayBuffer`
  pickles each stored frame once, and only its filled rows while it is not full);
- ``state.pt``: the random states (torch, CUDA, numpy's global generator, Python's ``random``, the model's action
  space, and every numpy generator reachable in the environments' wrapper chains: the env's ``np_random``, the
  distractor sources' generators);
- ``vecnormalize.pkl``: the ``VecNormalize`` statistics, when the model trains on one;
- ``manifest.json``, written last: the step of every part, their sizes, the requested ``total_timesteps``, the
  algorithm and the seed of the resumed run's first episode.

Writes are atomic: the parts go into a hidden temporary folder (``.step_<N>.tmp-<pid>``) that is renamed to
``step_<N>`` once complete, so a kill during a write leaves no folder that looks like a checkpoint; older
checkpoints beyond ``keep_last`` are deleted only after the new one is complete. A write that fails (a part that
cannot be saved, a full disk) removes its temporary folder and raises :class:`CheckpointWriteError` saying what
failed; the complete checkpoints already there are kept.

The episode in progress is not saved. **A resumed run starts a fresh episode**: SB3's ``_last_obs`` is replaced by
the observation of an env reset seeded with the checkpoint's ``episode_seed`` (derived from the model's seed and the
step), so a resumed run is deterministic. It continues exactly an uninterrupted run that also starts a fresh episode
at that step (:func:`start_fresh_episode`), on CPU with ``use_sde=False``.

The modules: :mod:`~sb3_dbc.checkpoints.layout` (the parts, the manifest, which folders are complete),
:mod:`~sb3_dbc.checkpoints.randomness` (the random states and the fresh episode), :mod:`~sb3_dbc.checkpoints.writing`
(:func:`write_checkpoint`, :class:`ResumableCheckpoint`), :mod:`~sb3_dbc.checkpoints.loading` (:func:`load_checkpoint`,
:func:`resume`). Everything public is importable from ``sb3_dbc.checkpoints``.
"""

from sb3_dbc.checkpoints.layout import (
    FORMAT,
    MANIFEST,
    PARTS,
    CheckpointError,
    complete_checkpoints,
    finished_run,
    latest_checkpoint,
    saved_counters,
)
from sb3_dbc.checkpoints.loading import load_checkpoint, resume
from sb3_dbc.checkpoints.randomness import episode_seed, random_states, restore_random_states, start_fresh_episode
from sb3_dbc.checkpoints.writing import CheckpointWriteError, ResumableCheckpoint, write_checkpoint

__all__ = [
    "FORMAT",
    "MANIFEST",
    "PARTS",
    "CheckpointError",
    "CheckpointWriteError",
    "ResumableCheckpoint",
    "complete_checkpoints",
    "episode_seed",
    "finished_run",
    "latest_checkpoint",
    "load_checkpoint",
    "random_states",
    "restore_random_states",
    "resume",
    "saved_counters",
    "start_fresh_episode",
    "write_checkpoint",
]
