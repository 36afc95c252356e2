"""How much a model's latent space ignores the background: re-render visited states under several backgrounds.

For every sampled state of a rollout, the physics states behind each frame of its observation stack are rendered
again (same camera, same agent pixels), and the background pixels, located exactly by MuJoCo's segmentation
rendering, are filled with the frames of ``n_backgrounds`` different background clips. The model's encoder then sees
the same state under different backgrounds, and different states under the same background:

* ``same_state_distance``: mean ``||z(s, b) - z(s, b')||_1`` over states ``s`` and background pairs ``b != b'``;
* ``different_state_distance``: mean ``||z(s, b) - z(s', b)||_1`` over backgrounds ``b`` and state pairs ``s != s'``;
* ``score = same_state_distance / different_state_distance``: 0 for an encoder that ignores the background, about 1
  or more for one that sees the background as much as the agent (lower is more invariant).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_dbc.analysis.encoding import check_model, encode_observations
from sb3_dbc.analysis.rollout import as_gym_env, check_spaces_match, find_wrapper, iter_rollout
from sb3_dbc.common.checks import check_int
from sb3_dbc.envs.distractor_registry import background_kinds
from sb3_dbc.envs.distractors import BackgroundSource
from sb3_dbc.envs.wrappers import ChannelFrameStack, DmcPixelObservation

#: The MuJoCo state saved and restored around re-renders: everything that the next ``mj_step`` reads, so the env
#: continues exactly as if nothing had been rendered.
PHYSICS_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def _pixel_wrapper(env: gym.Env) -> DmcPixelObservation:
    wrapper = find_wrapper(env, DmcPixelObservation)
    if wrapper is None:
        raise ValueError(
            "Expected a pixel env made by sb3_dbc.make_dmc_env(..., from_pixels=True) (no DmcPixelObservation wrapper "
            f"found in {env})."
        )
    return wrapper


def get_physics_state(env: gym.Env) -> np.ndarray:
    """The env's full MuJoCo integration state (what :func:`render_with_backgrounds` takes), as a new array.

    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env`.
    """
    return env.unwrapped.physics.get_state(PHYSICS_STATE_SPEC)  # type: ignore[attr-defined]


def render_with_backgrounds(
    env: gym.Env | VecEnv, physics_states: Sequence[np.ndarray], background_frames: np.ndarray
) -> np.ndarray:
    """Render a stacked observation of given physics states under each of several backgrounds.

    Frame ``t`` of the stack shows ``physics_states[t]`` with the env's camera; its background pixels (the env's
    ``background`` region, exact segmentation mask) are replaced by ``background_frames[b, t]``. The env's own state
    is restored afterwards, so it can keep stepping as if nothing happened.

    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env` (any distractor setting).
    :param physics_states: one state per stacked frame, oldest first, from :func:`get_physics_state`.
    :param background_frames: ``(n_backgrounds, len(physics_states), H, W, C)`` uint8, ``C`` = 1 (grey) or 3.
    :return: ``(n_backgrounds, len(physics_states) * 3, H, W)`` uint8: one observation per background, laid out
        like the env's observations (channel-first frames concatenated, oldest first).
    """
    pixel = _pixel_wrapper(as_gym_env(env))
    camera = pixel.camera
    physics = pixel.unwrapped.physics  # type: ignore[attr-defined]
    background_frames = np.asarray(background_frames)
    n_frames = len(physics_states)
    if n_frames < 1:
        raise ValueError("physics_states is empty: give one state per stacked frame.")
    expected = (n_frames, camera.height, camera.width)
    if (
        background_frames.ndim != 5
        or background_frames.shape[1:4] != expected
        or background_frames.shape[4] not in (1, 3)
        or background_frames.dtype != np.uint8
    ):
        raise ValueError(
            f"background_frames must be uint8 of shape (n_backgrounds, {n_frames}, {camera.height}, {camera.width}, 1 or 3),"
            f" got {background_frames.dtype} {background_frames.shape}."
        )
    n_backgrounds = background_frames.shape[0]
    out = np.empty((n_backgrounds, 3 * n_frames, camera.height, camera.width), dtype=np.uint8)
    current = physics.get_state(PHYSICS_STATE_SPEC)
    try:
        for t, state in enumerate(physics_states):
            physics.set_state(np.asarray(state, dtype=np.float64), PHYSICS_STATE_SPEC)
            physics.forward()  # positions of bodies and cameras for the new qpos
            rgb = camera.render_rgb()
            mask = camera.background_mask()[..., None]
            for b in range(n_backgrounds):
                # The agent pixels are rendered once; only the background pixels differ between the backgrounds.
                frame = np.where(mask, background_frames[b, t], rgb)
                out[b, 3 * t : 3 * t + 3] = frame.transpose(2, 0, 1)
    finally:
        physics.set_state(current, PHYSICS_STATE_SPEC)
        physics.forward()
    return out


def sample_background_clips(source: BackgroundSource, n_clips: int, n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``n_clips`` independent clips of ``n_frames`` consecutive frames from a background source.

    Each clip starts a new episode of the source (its own generator drawn from ``rng``), so the clips differ (other
    disc positions, another photograph or video). The source is left in the state of the last clip.

    :return: ``(n_clips, n_frames, H, W, C)`` uint8.
    """
    clips = np.empty((n_clips, n_frames, source.height, source.width, source.channels), dtype=np.uint8)
    for clip in clips:
        clip[0] = source.reset(np.random.default_rng(int(rng.integers(2**63))))
        for t in range(1, n_frames):
            clip[t] = source.step()
    return clips


def _mean_pairwise_l1(latents: th.Tensor) -> float:
    """Mean L1 distance over the pairs ``i < j`` of the middle axis, averaged over the first: latents ``(G, M, d)``."""
    distances = th.cdist(latents, latents, p=1)  # (G, M, M)
    rows, cols = th.triu_indices(latents.shape[1], latents.shape[1], offset=1)
    return float(distances[:, rows, cols].mean())


def invariance_score(
    model: BaseAlgorithm,
    env: gym.Env | VecEnv,
    n_states: int = 64,
    n_backgrounds: int = 4,
    *,
    sample_every: int = 5,
    actions: str = "model",
    deterministic: bool = False,
    extractor: str = "critic",
    background_source: BackgroundSource | None = None,
    seed: int | None = 0,
    batch_size: int = 256,
    return_observations: bool = False,
) -> dict[str, Any]:
    """Background invariance of a model's latent space (lower score = more invariant).

    Visits states of ``env`` (the model's policy by default), keeps one every ``sample_every`` agent steps until
    ``n_states`` are kept, and renders each under ``n_backgrounds`` background clips: the same clips for every state,
    each frame of the stack with its own physics state and its own clip frame (see :func:`render_with_backgrounds`).
    The observations are encoded by the model's features extractor (``extractor``; for DBCSAC the critic's encoder,
    which the bisimulation loss trains), with the model's own image scaling.

    Works for any SB3 model with a features extractor and the env's observation shape (DBCSAC, SAC with the same
    encoder class, ...), so models can be compared on the same env and seed.

    :param model: the model to analyse.
    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env` with a distractor (or pass ``background_source``);
        it is reset with ``seed`` and stepped, and left mid-episode.
    :param n_states: states kept (>= 2).
    :param n_backgrounds: background clips (>= 2).
    :param sample_every: agent steps between kept states (nearby states look alike).
    :param actions: "model" (``model.predict``) or "random" (uniform actions).
    :param deterministic: with "model", take the policy's deterministic actions.
    :param extractor: "critic" or "actor": whose features extractor encodes (see
        :func:`~sb3_dbc.analysis.encoding.get_features_extractor`).
    :param background_source: draw the background clips from this source instead of the env's own distractor, e.g.
        an :class:`~sb3_dbc.envs.distractors.IdealGasBackground` for a model trained on video; same size as the frames.
    :param seed: seeds the rollout, the actions and the background clips.
    :param batch_size: observations per encoder forward pass.
    :param return_observations: also return the rendered observations under ``"observations"``, shape
        ``(n_backgrounds, n_states, C, H, W)`` uint8 (e.g. to look at one state under every background).
    :return: ``{"same_state_distance", "different_state_distance", "score", "n_states", "n_backgrounds"}`` (and
        ``"observations"`` if asked); ``score`` is NaN if every state has the same latent (a constant encoder).
    """
    check_model(model)
    n_states = check_int("n_states", n_states, 2)
    n_backgrounds = check_int("n_backgrounds", n_backgrounds, 2)
    sample_every = check_int("sample_every", sample_every, 1)
    check_int("batch_size", batch_size, minimum=1)
    gym_env = as_gym_env(env)
    pixel = _pixel_wrapper(gym_env)
    check_spaces_match(model, gym_env)
    stack = find_wrapper(gym_env, ChannelFrameStack)
    num_stack = stack.num_stack if stack is not None else 1
    source = background_source if background_source is not None else pixel.background
    if source is None:
        kinds = " or ".join(repr(kind) for kind in background_kinds())
        raise ValueError(
            f"invariance_score needs backgrounds to vary: the env has distractor='none'. Use an env with "
            f"distractor={kinds}, or pass background_source=."
        )
    if (source.height, source.width) != (pixel.camera.height, pixel.camera.width):
        raise ValueError(
            f"background_source frames are {source.height}x{source.width}, the env renders "
            f"{pixel.camera.height}x{pixel.camera.width}."
        )

    rng = np.random.default_rng(seed)
    # Clips first: the env's reset below restarts the env's own source with the env's generator.
    clips = sample_background_clips(source, n_backgrounds, num_stack, rng)
    observations = np.empty((n_backgrounds, n_states, *gym_env.observation_space.shape), dtype=np.uint8)
    history: deque[np.ndarray] = deque(maxlen=num_stack)
    kept, steps = 0, 0
    for _, is_reset in iter_rollout(model, gym_env, actions, deterministic, seed):
        state = get_physics_state(gym_env)
        if is_reset:
            # After a reset the env's stack repeats the reset frame: so does the history.
            history.extend([state] * num_stack)
            steps = 0
        else:
            history.append(state)
            steps += 1
        if steps % sample_every == 0:
            observations[:, kept] = render_with_backgrounds(gym_env, list(history), clips)
            kept += 1
            if kept == n_states:
                break

    flat = observations.reshape(n_backgrounds * n_states, *observations.shape[2:])
    latents = th.as_tensor(encode_observations(model, flat, extractor, batch_size), dtype=th.float64)
    latents = latents.reshape(n_backgrounds, n_states, -1)  # (backgrounds, states, d)
    result: dict[str, Any] = {
        "same_state_distance": _mean_pairwise_l1(latents.transpose(0, 1)),  # pairs of backgrounds, per state
        "different_state_distance": _mean_pairwise_l1(latents),  # pairs of states, per background
        "n_states": n_states,
        "n_backgrounds": n_backgrounds,
    }
    different = result["different_state_distance"]
    result["score"] = result["same_state_distance"] / different if different > 0 else float("nan")
    if return_observations:
        result["observations"] = observations
    return result
