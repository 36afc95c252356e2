"""Probes: the same physics states re-rendered under several backgrounds, colours or camera poses.

For every kept state (:func:`collect_physics_states`), the physics states behind each frame of its observation stack are
rendered again (same camera, same agent pixels), and the background pixels, located exactly by MuJoCo's segmentation
rendering, are filled with the frames of ``n_backgrounds`` different background clips (:func:`render_probe`,
:func:`render_with_backgrounds`). :mod:`sb3_dbc.analysis.invariance` scores an encoder on them.

Other axes (``axis=``, :data:`PROBE_AXES`): ``"color"`` re-renders each state under ``n_backgrounds`` colour offsets of
the agent (drawn by a :class:`~sb3_dbc.envs.scene_axes.ColorDistraction` over the model's original colours, the same
offsets for every state), ``"camera"`` under ``n_backgrounds`` camera poses (a
:class:`~sb3_dbc.envs.scene_axes.CameraDistraction`'s pose around each state's pivot). Along those axes the
background is one clip of the env's source (the same for every variation and state; the plain scene without a
distractor). The env is left exactly as it was: physics state, model colours, camera pose and background stream.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_dbc.analysis.rollout import as_gym_env, find_wrapper, iter_rollout
from sb3_dbc.common.checks import check_choice, check_int, check_number
from sb3_dbc.envs.distractor_registry import background_kinds
from sb3_dbc.envs.distractors import BackgroundSource
from sb3_dbc.envs.rendering import composite_background
from sb3_dbc.envs.scene_axes import CameraDistraction, ColorDistraction, SceneDistraction, keeps_upper_quadrant
from sb3_dbc.envs.wrappers import ChannelFrameStack, DmcPixelObservation

__all__ = [
    "PHYSICS_STATE_SPEC",
    "PROBE_AXES",
    "check_probe",
    "collect_physics_states",
    "get_physics_state",
    "pixel_wrapper",
    "render_probe",
    "render_with_backgrounds",
    "sample_background_clips",
    "stack_size",
]

#: The MuJoCo state saved and restored around re-renders: everything that the next ``mj_step`` reads, so the env
#: continues exactly as if nothing had been rendered.
PHYSICS_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
#: The axes a probe varies (``render_probe(axis=...)``): one state re-rendered under several of its values.
PROBE_AXES = ("background", "color", "camera")


def pixel_wrapper(env: gym.Env) -> DmcPixelObservation:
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


def _render_variations(
    pixel: DmcPixelObservation,
    physics_states: Sequence[np.ndarray],
    n_variations: int,
    background_frames: np.ndarray | None,
    vary: Callable[[int], None] | None = None,
) -> np.ndarray:
    """Render the stack of ``physics_states`` ``n_variations`` times: ``vary(v)`` changes the scene (colours, camera)
    after each state is set and before variation ``v`` is rendered; ``background_frames[v, t]`` (or ``[0, t]`` for a
    single clip) fills the background of frame ``t``. Everything the renders change is put back."""
    camera = pixel.camera
    physics = pixel.unwrapped.physics  # type: ignore[attr-defined]
    n_frames = len(physics_states)
    out = np.empty((n_variations, 3 * n_frames, camera.height, camera.width), dtype=np.uint8)
    floor_alpha = 1.0 if camera.floor_alpha is None else camera.floor_alpha
    saved_state = physics.get_state(PHYSICS_STATE_SPEC)
    model, data = physics.model, physics.data
    saved = {
        "geom_rgba": np.array(model.geom_rgba),
        "mat_rgba": np.array(model.mat_rgba),
        "cam_xpos": np.array(data.cam_xpos),
        "cam_xmat": np.array(data.cam_xmat),
    }
    try:
        for t, state in enumerate(physics_states):
            physics.set_state(np.asarray(state, dtype=np.float64), PHYSICS_STATE_SPEC)
            physics.forward()  # positions of bodies and cameras for the new qpos
            rgb = None
            for v in range(n_variations):
                if vary is not None:
                    vary(v)
                if rgb is None or vary is not None:  # along the background axis the scene is rendered once
                    rgb = camera.render_rgb()
                    masks = camera.background_masks() if background_frames is not None else None
                frame = rgb.copy()
                if masks is not None:
                    background = background_frames[v if len(background_frames) > 1 else 0, t]
                    composite_background(frame, background, *masks, floor_alpha)
                out[v, 3 * t : 3 * t + 3] = frame.transpose(2, 0, 1)
    finally:
        physics.set_state(saved_state, PHYSICS_STATE_SPEC)
        physics.forward()
        model.geom_rgba[:] = saved["geom_rgba"]
        model.mat_rgba[:] = saved["mat_rgba"]
        data.cam_xpos[:] = saved["cam_xpos"]  # the env's own (distracted) camera pose
        data.cam_xmat[:] = saved["cam_xmat"]
    return out


def render_with_backgrounds(
    env: gym.Env | VecEnv, physics_states: Sequence[np.ndarray], background_frames: np.ndarray
) -> np.ndarray:
    """Render a stacked observation of given physics states under each of several backgrounds.

    Frame ``t`` of the stack shows ``physics_states[t]`` with the env's camera; its background pixels (the env's
    ``background`` region, exact segmentation mask, and the floor blended with the env's ``floor_alpha``) take
    ``background_frames[b, t]``. The env's own state (physics, colours, camera pose) is restored afterwards, so it can
    keep stepping as if nothing happened.

    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env` (any distractor setting).
    :param physics_states: one state per stacked frame, oldest first, from :func:`get_physics_state`.
    :param background_frames: ``(n_backgrounds, len(physics_states), H, W, C)`` uint8, ``C`` = 1 (grey) or 3.
    :return: ``(n_backgrounds, len(physics_states) * 3, H, W)`` uint8: one observation per background, laid out
        like the env's observations (channel-first frames concatenated, oldest first).
    """
    pixel = pixel_wrapper(as_gym_env(env))
    camera = pixel.camera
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
    return _render_variations(pixel, physics_states, background_frames.shape[0], background_frames)


def _env_axis(env: gym.Env, name: str) -> Any:
    """The env's own distraction of axis ``name`` ("color", "camera"), or None."""
    scene = find_wrapper(env, SceneDistraction)
    return None if scene is None else dict(scene.axes).get(name)


def _domain(env: gym.Env) -> str | None:
    """The dm-control domain of ``env`` (its task's module name, e.g. "reacher"), or None if unknown."""
    task = getattr(getattr(env.unwrapped, "_env", None), "task", None)
    return None if task is None else type(task).__module__.rsplit(".", 1)[-1]


def _axis_scale(env: gym.Env, axis: str, own: Any, axis_scale: float | None) -> float:
    if axis_scale is not None:
        return check_number("axis_scale", axis_scale, 0.0, 1.0, low_open=True)
    if own is None:
        raise ValueError(
            f"axis={axis!r}: the env has no {axis} distraction to take the scale from; pass axis_scale= (in (0, 1], "
            f"e.g. 0.3, the Distracting Control Suite's hard level) or make the env with {axis}_scale="
        )
    return float(own.scale)


def _axis_variations(
    env: gym.Env, pixel: DmcPixelObservation, axis: str, n_variations: int, axis_scale: float | None, seed: int | None
) -> Callable[[int], None]:
    """``vary(v)``: put the scene in variation ``v`` of ``axis`` ("color" or "camera") for the state just set."""
    physics = pixel.unwrapped.physics  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    own = _env_axis(env, axis)
    scale = _axis_scale(env, axis, own, axis_scale)
    if axis == "color":
        # Over the original colours: the env's own distraction knows them (the model holds this episode's).
        colour = own.variant(scale) if own is not None else ColorDistraction(physics, scale)
        seeds = [int(rng.integers(2**63)) for _ in range(n_variations)]
        return lambda v: colour.reset(np.random.default_rng(seeds[v]))
    domain = _domain(env)
    upper = own.upper_quadrant if own is not None else domain is None or keeps_upper_quadrant(domain)
    camera = CameraDistraction(physics, pixel.camera.camera_id, scale, upper_quadrant=upper)
    poses = [rng.uniform(camera.low, camera.high) for _ in range(n_variations)]
    return lambda v: camera.set_pose(poses[v])


def sample_background_clips(source: BackgroundSource, n_clips: int, n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``n_clips`` independent clips of ``n_frames`` consecutive frames from a background source.

    Each clip starts a new episode of the source (its own generator drawn from ``rng``), so the clips differ (other
    disc positions, another photograph or video). The source is left in the state of the last clip
    (:func:`render_probe` puts the env's own source back where it was).

    :return: ``(n_clips, n_frames, H, W, C)`` uint8.
    """
    clips = np.empty((n_clips, n_frames, source.height, source.width, source.channels), dtype=np.uint8)
    for clip in clips:
        clip[0] = source.reset(np.random.default_rng(int(rng.integers(2**63))))
        for t in range(1, n_frames):
            clip[t] = source.step()
    return clips


def stack_size(env: gym.Env) -> int:
    stack = find_wrapper(env, ChannelFrameStack)
    return stack.num_stack if stack is not None else 1


def collect_physics_states(
    env: gym.Env | VecEnv,
    n_states: int = 64,
    *,
    sample_every: int = 5,
    actions: str = "random",
    model: BaseAlgorithm | None = None,
    deterministic: bool = False,
    seed: int | None = 0,
) -> np.ndarray:
    """Visit states of ``env`` and keep the physics states behind ``n_states`` observations.

    One kept state every ``sample_every`` agent steps (nearby states look alike); each kept entry holds one physics
    state per stacked frame, oldest first, as the env's frame stack saw them (after a reset: the reset state
    repeated). With ``actions="random"`` (default) the states depend only on the env and the seed, so every model
    scored on them (:func:`render_probe`, :func:`score_observations`) is compared on identical states.

    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env` (reset with ``seed``, left mid-episode).
    :param n_states: states kept (>= 2).
    :param sample_every: agent steps between kept states.
    :param actions: "random" (uniform actions) or "model" (``model.predict``: each model visits its own states).
    :param model: the model whose policy acts with ``actions="model"``.
    :param deterministic: with "model", the policy's deterministic actions.
    :param seed: seeds the rollout and the random actions.
    :return: ``(n_states, frame_stack, state_size)`` float64.
    """
    n_states = check_int("n_states", n_states, 2)
    sample_every = check_int("sample_every", sample_every, 1)
    gym_env = as_gym_env(env)
    pixel_wrapper(gym_env)
    num_stack = stack_size(gym_env)
    kept: list[np.ndarray] = []
    history: deque[np.ndarray] = deque(maxlen=num_stack)
    steps = 0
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
            kept.append(np.stack(history))
            if len(kept) == n_states:
                break
    return np.stack(kept)


def render_probe(
    env: gym.Env | VecEnv,
    physics_states: np.ndarray,
    n_backgrounds: int = 6,
    *,
    axis: str = "background",
    axis_scale: float | None = None,
    background_source: BackgroundSource | None = None,
    seed: int | None = 0,
) -> np.ndarray:
    """Render every state of ``physics_states`` under ``n_backgrounds`` variations of one axis (the same variations for
    every state): the observations :func:`score_observations` scores. Rendered once, they can score any number of
    models (checkpoints of one run, several methods) on exactly the same pixels.

    :param env: a pixel env made by :func:`sb3_dbc.make_dmc_env`: with a distractor (or ``background_source``) for
        ``axis="background"``; left exactly as it was (physics state, colours, camera pose, background stream).
    :param physics_states: ``(n_states, frame_stack, state_size)`` from :func:`collect_physics_states`.
    :param n_backgrounds: variations (>= 2): background clips, colour offsets or camera poses.
    :param axis: what varies, one of :data:`PROBE_AXES`: "background" (clips of the env's distractor or of
        ``background_source``), "color" (offsets of the agent's colours, uniform in ``[-scale, scale]`` per channel,
        as :class:`~sb3_dbc.envs.scene_axes.ColorDistraction` draws them) or "camera" (poses of the env's camera
        around each state's pivot, as :class:`~sb3_dbc.envs.scene_axes.CameraDistraction` draws them). Along
        "color" and "camera" the background is one clip of the env's source (or ``background_source``), the same
        for every variation; the camera is the model's own (stock) camera except along "camera", the colours the
        env's current ones except along "color".
    :param axis_scale: with "color" or "camera": the scale, in (0, 1]; None: the env's own distraction's scale
        (an error if the env has none).
    :param background_source: draw the clips from this source instead of the env's own distractor (same frame size).
    :param seed: seeds the clips and the variations.
    :return: ``(n_backgrounds, n_states, *observation_shape)`` uint8.
    """
    n_backgrounds = check_int("n_backgrounds", n_backgrounds, 2)
    check_choice("axis", axis, PROBE_AXES)
    gym_env = as_gym_env(env)
    pixel = pixel_wrapper(gym_env)
    source = background_source if background_source is not None else pixel.background
    if source is None and axis == "background":
        kinds = " or ".join(repr(kind) for kind in background_kinds())
        raise ValueError(
            f"Scoring invariance needs backgrounds to vary: the env has distractor='none'. Use an env with "
            f"distractor={kinds}, pass background_source=, or vary another axis (axis='color' or 'camera')."
        )
    if source is not None and (source.height, source.width) != (pixel.camera.height, pixel.camera.width):
        raise ValueError(
            f"background_source frames are {source.height}x{source.width}, the env renders "
            f"{pixel.camera.height}x{pixel.camera.width}."
        )
    physics_states = np.asarray(physics_states, dtype=np.float64)
    num_stack = stack_size(gym_env)
    if physics_states.ndim != 3 or physics_states.shape[1] != num_stack or len(physics_states) < 2:
        raise ValueError(
            f"physics_states must have shape (n_states >= 2, {num_stack} (the env's frame stack), state_size), "
            f"got {physics_states.shape}."
        )
    rng = np.random.default_rng(seed)
    vary = None
    if axis != "background":
        vary = _axis_variations(gym_env, pixel, axis, n_backgrounds, axis_scale, int(rng.integers(2**63)))
    elif axis_scale is not None:
        raise ValueError(f"axis_scale={axis_scale!r} is only used with axis='color' or 'camera', got axis='background'")
    clips = None
    if source is not None:
        saved = source.get_state()  # the env's own source goes on where it was
        try:
            clips = sample_background_clips(source, n_backgrounds if axis == "background" else 1, num_stack, rng)
        finally:
            source.set_state(saved)
    observations = np.empty((n_backgrounds, len(physics_states), *gym_env.observation_space.shape), dtype=np.uint8)
    for index, history in enumerate(physics_states):
        observations[:, index] = _render_variations(pixel, list(history), n_backgrounds, clips, vary)
    return observations


def check_probe(observations: np.ndarray) -> np.ndarray:
    observations = np.asarray(observations)
    if observations.ndim < 3 or observations.shape[0] < 2 or observations.shape[1] < 2:
        raise ValueError(
            "observations must have shape (n_backgrounds >= 2, n_states >= 2, *observation_shape) (see render_probe), "
            f"got {observations.shape}."
        )
    return observations
