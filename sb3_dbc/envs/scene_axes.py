"""Colour and camera distractions on the MuJoCo scene, and the difficulty presets of the distraction suites.

Next to the background (:mod:`sb3_dbc.envs.distractor_registry`), the Distracting Control Suite (Stone et al. 2021)
varies two more axes, both applied here to the MuJoCo scene itself, never as a pixel filter:

* **colour** (:class:`ColorDistraction`): a per-episode random RGB offset of every colour the agent is drawn with
  (``mat_rgba`` of the materials of the task's bodies, ``geom_rgba`` of their geoms without a material), uniform in
  ``[-scale, scale]``, the colour clipped to ``[0, 1]``; with ``floor=True`` the world body's planes (the floor, the
  arena walls) too. Dynamic: a random walk of the offsets, step std ``0.03 * scale``, kept in ``[-scale, scale]``.
  The original colours are kept, so every episode starts from them.
* **camera** (:class:`CameraDistraction`): the observation camera moved on a sphere around the point it looks at:
  vertical and horizontal angle and roll offsets in ``[-pi/2 * scale, pi/2 * scale]``, the distance multiplied by a
  zoom in ``[1 - 0.5 * scale, 1 + 1.5 * scale]``; the camera is kept above that point (the upper quadrant) except in
  reacher, whose camera looks straight down. Dynamic: a bounded velocity random walk (velocity std ``0.1 * scale``,
  at most ``0.4 * scale`` per step; roll std ``pi/300 * scale``, at most ``pi/50 * scale``), the position clipped to
  the static bounds (the velocity of a clipped coordinate is zeroed). The pose is written to the camera's
  ``data.cam_xpos`` / ``data.cam_xmat`` after MuJoCo computes it (:func:`mujoco.mj_camlight`) and before each render;
  MuJoCo recomputes it at the next step, and nothing in the dynamics reads it.

Both are drawn from their own generator, seeded from the env seed (so switching one axis on leaves the other's draws
unchanged), once per episode at reset; dynamic walks advance once per agent step (one render). Their current values
are in ``info["distraction"]`` after every reset and step. The segmentation background mask is rendered with the
same camera and model, so it stays exact.

The suites' named settings for ``make_dmc_env(difficulty=...)``, :data:`~sb3_dbc.envs.difficulty.DIFFICULTY_PRESETS`,
are in :mod:`sb3_dbc.envs.difficulty`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_dbc.common.checks import check_bool, check_number

# Re-exported: the presets' path before they had a module of their own.
from sb3_dbc.envs.difficulty import (
    DCS_DEFAULT_FLOOR_ALPHA,
    DCS_FLOOR_ALPHAS,
    DCS_SCALES,
    DCS_VIDEO_COUNTS,
    DIFFICULTY_ID_INFIXES,
    DIFFICULTY_PRESETS,
    dcs_floor_alpha,
)

if TYPE_CHECKING:  # MuJoCo is imported where it is used: importing this module for its figures loads none
    from dm_control.mujoco.engine import Physics

__all__ = [
    "CAMERA_ANGLE_DELTA",
    "CAMERA_MAX_ROLL_VELOCITY",
    "CAMERA_MAX_VELOCITY",
    "CAMERA_ROLL_STD",
    "CAMERA_VELOCITY_STD",
    "CAMERA_ZOOM_IN",
    "CAMERA_ZOOM_OUT",
    "COLOR_STEP_STD",
    "DCS_DEFAULT_FLOOR_ALPHA",
    "DCS_FLOOR_ALPHAS",
    "DCS_SCALES",
    "DCS_VIDEO_COUNTS",
    "DIFFICULTY_ID_INFIXES",
    "DIFFICULTY_PRESETS",
    "SCENE_AXIS_ARGUMENTS",
    "CameraDistraction",
    "ColorDistraction",
    "SceneAxesSpec",
    "SceneDistraction",
    "dcs_floor_alpha",
    "keeps_upper_quadrant",
]

# The Distracting Control Suite's figures (Stone et al. 2021) of the colour and camera axes, all multiplied by
# the difficulty scale.
#: Step std of the dynamic colour walk, per unit of scale.
COLOR_STEP_STD = 0.03
#: Largest vertical / horizontal angle and roll offset of the camera, radians per unit of scale.
CAMERA_ANGLE_DELTA = math.pi / 2
#: Zoom bounds per unit of scale: the distance to the target shrinks by up to 0.5 and grows by up to 1.5 times it.
CAMERA_ZOOM_IN = 0.5
CAMERA_ZOOM_OUT = 1.5
#: Dynamic camera: velocity std and largest velocity (per agent step) of the angles and the zoom, per unit of scale.
CAMERA_VELOCITY_STD = 0.1
CAMERA_MAX_VELOCITY = 0.4
#: Dynamic camera: roll velocity std and largest roll velocity, per unit of scale.
CAMERA_ROLL_STD = math.pi / 300
CAMERA_MAX_ROLL_VELOCITY = math.pi / 50
#: Domains whose camera may leave the upper quadrant (reacher's looks straight down).
FREE_ELEVATION_DOMAINS = ("reacher",)

# Salts of the per-axis generators: each axis draws the same values whichever other axes are on.
_AXIS_SALTS = {"color": 1, "camera": 2}


def keeps_upper_quadrant(domain: str) -> bool:
    """Whether the camera distraction keeps ``domain``'s camera above the point it looks at (all but reacher)."""
    return domain not in FREE_ELEVATION_DOMAINS


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """3x3 matrix of the rotation by ``angle`` (radians, right-handed) about the unit vector ``axis``."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return c * np.eye(3) + s * cross + (1.0 - c) * np.outer(axis, axis)


class ColorDistraction:
    """Per-episode random offsets of the agent's colours, applied to the MuJoCo model (see the module docstring).

    A geom whose rgba is MuJoCo's default and that has a material is drawn in its material's colour, so its
    material is offset; any other geom is offset itself. A material shared with a geom that is not distracted
    (e.g. the floor's) is left alone, so only the distracted geoms change colour.

    :param physics: dm-control physics of the task.
    :param scale: largest offset of a channel, in [0, 1].
    :param dynamic: random-walk the offsets every step (else they are fixed for the episode).
    :param floor: also offset the world body's planes (the floor, and the arena walls where present).
    """

    def __init__(self, physics: Physics, scale: float, dynamic: bool = False, floor: bool = False) -> None:
        self.physics = physics
        self.scale = check_number("color_scale", scale, 0.0, 1.0)
        self.dynamic = check_bool("color_dynamic", dynamic)
        self.floor = check_bool("color_floor", floor)
        model = physics.model
        on_world = model.geom_bodyid == 0
        selected = ~on_world
        if self.floor:
            import mujoco

            selected |= on_world & (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
        default_rgba = np.all(np.isclose(model.geom_rgba, [0.5, 0.5, 0.5, 1.0]), axis=1)
        uses_material = (model.geom_matid >= 0) & default_rgba
        kept_materials = set(model.geom_matid[uses_material & ~selected].tolist())
        self.material_ids = np.array(
            sorted(set(model.geom_matid[uses_material & selected].tolist()) - kept_materials), dtype=np.int64
        )
        self.geom_ids = np.flatnonzero(selected & ~uses_material)
        self._mat_rgb0 = np.array(model.mat_rgba[self.material_ids, :3], dtype=np.float64)
        self._geom_rgb0 = np.array(model.geom_rgba[self.geom_ids, :3], dtype=np.float64)
        self.material_offsets = np.zeros_like(self._mat_rgb0)
        self.geom_offsets = np.zeros_like(self._geom_rgb0)
        self._rng = np.random.default_rng()

    def reset(self, rng: np.random.Generator) -> None:
        """Draw this episode's offsets with ``rng`` (kept for the dynamic walk) and apply them."""
        self._rng = rng
        self.material_offsets = rng.uniform(-self.scale, self.scale, self._mat_rgb0.shape)
        self.geom_offsets = rng.uniform(-self.scale, self.scale, self._geom_rgb0.shape)
        self._apply()

    def variant(self, scale: float | None = None) -> ColorDistraction:
        """A static copy over the same colours, with the same original colours, at ``scale`` (None: this one's).

        It writes the same model (so the env's own distraction's offsets and generator are left as they are): used
        to re-render one state under other colours (:func:`~sb3_dbc.analysis.probes.render_probe`).
        """
        other = copy.copy(self)
        other.scale = self.scale if scale is None else check_number("axis_scale", scale, 0.0, 1.0)
        other.dynamic = False
        other.material_offsets = np.zeros_like(self._mat_rgb0)
        other.geom_offsets = np.zeros_like(self._geom_rgb0)
        other._rng = np.random.default_rng()
        return other

    def step(self) -> None:
        """Advance the dynamic walk by one step (nothing if static)."""
        if not self.dynamic or self.scale == 0.0:
            return
        std = COLOR_STEP_STD * self.scale
        for offsets in (self.material_offsets, self.geom_offsets):
            offsets += self._rng.normal(0.0, std, offsets.shape)
            np.clip(offsets, -self.scale, self.scale, out=offsets)
        self._apply()

    def _apply(self) -> None:
        model = self.physics.model
        # Always from the original colours: offsets never accumulate across episodes.
        model.mat_rgba[self.material_ids, :3] = np.clip(self._mat_rgb0 + self.material_offsets, 0.0, 1.0)
        model.geom_rgba[self.geom_ids, :3] = np.clip(self._geom_rgb0 + self.geom_offsets, 0.0, 1.0)

    def restore(self) -> None:
        """Put the original colours back."""
        self.material_offsets = np.zeros_like(self._mat_rgb0)
        self.geom_offsets = np.zeros_like(self._geom_rgb0)
        self._apply()

    def info(self) -> dict[str, Any]:
        """The current offsets (copies): ``material_ids``, ``material_offsets`` (n, 3), ``geom_ids``, ``geom_offsets``."""
        return {
            "scale": self.scale,
            "dynamic": self.dynamic,
            "material_ids": self.material_ids.copy(),
            "material_offsets": self.material_offsets.copy(),
            "geom_ids": self.geom_ids.copy(),
            "geom_offsets": self.geom_offsets.copy(),
        }


class CameraDistraction:
    """Per-episode perturbation of a model camera around the point it looks at (see the module docstring).

    The pivot is the point on the camera's optical axis nearest its reference point (the camera's target body, or
    the centre of mass of the subtree it tracks or is attached to; of the whole model for a world camera), found at
    each reset; the camera orbits it at the episode's angles and zoom. With all offsets zero the view is the stock one.

    :param physics: dm-control physics of the task.
    :param camera_id: a fixed camera of the model (not -1: the free camera is not a model camera).
    :param scale: difficulty scale, in [0, 1].
    :param dynamic: random-walk the pose every step (else it is fixed for the episode).
    :param upper_quadrant: keep the camera above the pivot (elevation in [0, pi/2], or the stock elevation if lower).
    """

    #: The pose coordinates, in the order of :attr:`position`.
    COORDINATES = ("vertical", "horizontal", "roll", "zoom")

    def __init__(
        self, physics: Physics, camera_id: int, scale: float, dynamic: bool = False, upper_quadrant: bool = True
    ) -> None:
        if camera_id < 0:
            raise ValueError(
                f"camera distraction needs a model camera, got camera_id={camera_id} (the free camera); use 0 or above"
            )
        self.physics = physics
        self.camera_id = int(camera_id)
        self.scale = check_number("camera_scale", scale, 0.0, 1.0)
        self.dynamic = check_bool("camera_dynamic", dynamic)
        self.upper_quadrant = check_bool("upper_quadrant", upper_quadrant)
        angle = CAMERA_ANGLE_DELTA * self.scale
        self.low = np.array([-angle, -angle, -angle, 1.0 - CAMERA_ZOOM_IN * self.scale])
        self.high = np.array([angle, angle, angle, 1.0 + CAMERA_ZOOM_OUT * self.scale])
        self.velocity_std = self.scale * np.array(
            [CAMERA_VELOCITY_STD, CAMERA_VELOCITY_STD, CAMERA_ROLL_STD, CAMERA_VELOCITY_STD]
        )
        self.max_velocity = self.scale * np.array(
            [CAMERA_MAX_VELOCITY, CAMERA_MAX_VELOCITY, CAMERA_MAX_ROLL_VELOCITY, CAMERA_MAX_VELOCITY]
        )
        self.position = np.array([0.0, 0.0, 0.0, 1.0])
        self.velocity = np.zeros(4)
        self.vertical = 0.0  # the vertical offset applied, after the upper-quadrant clip
        self._distance = 1.0
        self._rng = np.random.default_rng()

    def _stock_pose(self) -> tuple[np.ndarray, np.ndarray]:
        import mujoco

        model, data = self.physics.model, self.physics.data
        mujoco.mj_camlight(model.ptr, data.ptr)  # the model's own pose for the current state
        return np.array(data.cam_xpos[self.camera_id]), np.array(data.cam_xmat[self.camera_id]).reshape(3, 3)

    def _reference_point(self) -> np.ndarray:
        model, data = self.physics.model, self.physics.data
        target = int(model.cam_targetbodyid[self.camera_id])
        if target >= 0:
            return np.array(data.xpos[target])
        return np.array(data.subtree_com[int(model.cam_bodyid[self.camera_id])])

    def reset(self, rng: np.random.Generator) -> None:
        """Draw this episode's pose with ``rng`` (kept for the dynamic walk), find the pivot and apply the pose."""
        self._rng = rng
        self.set_pose(rng.uniform(self.low, self.high))

    def set_pose(self, position: np.ndarray) -> None:
        """Put the camera at ``position`` (:attr:`COORDINATES` offsets, within :attr:`low` / :attr:`high`) around the
        pivot of the current state, at rest (zero velocity): what :meth:`reset` does with its draw."""
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (4,) or np.any(position < self.low - 1e-12) or np.any(position > self.high + 1e-12):
            raise ValueError(
                f"camera pose must be 4 numbers ({', '.join(self.COORDINATES)}) within {self.low.tolist()} and "
                f"{self.high.tolist()}, got {position.tolist()}"
            )
        self.position = position.copy()
        self.velocity = np.zeros(4)
        position, xmat = self._stock_pose()
        forward = -xmat[:, 2]  # a MuJoCo camera looks along its -z axis
        # Never a pivot behind (or at) the camera.
        self._distance = max(float(np.dot(self._reference_point() - position, forward)), 0.1)
        self._apply(position, xmat)

    def step(self) -> None:
        """Advance the dynamic walk by one step (if dynamic) and apply the pose to the state just stepped."""
        if self.dynamic and self.scale > 0.0:
            self.velocity = np.clip(
                self.velocity + self._rng.normal(0.0, 1.0, 4) * self.velocity_std, -self.max_velocity, self.max_velocity
            )
            moved = self.position + self.velocity
            self.position = np.clip(moved, self.low, self.high)
            self.velocity[moved != self.position] = 0.0  # a bounded walk: stop at the bound
        self._apply(*self._stock_pose())

    def _apply(self, position: np.ndarray, xmat: np.ndarray) -> None:
        vertical, horizontal, roll, zoom = self.position
        offset = xmat[:, 2] * self._distance  # pivot -> camera
        pivot = position - offset
        if self.upper_quadrant:
            elevation = math.asin(float(np.clip(xmat[2, 2], -1.0, 1.0)))
            vertical = float(np.clip(vertical, min(0.0, elevation) - elevation, math.pi / 2 - elevation))
        self.vertical = float(vertical)
        # Tilt about the camera's right axis (a negative angle raises the camera), then turn about the world z axis.
        rotation = _rotation(np.array([0.0, 0.0, 1.0]), horizontal) @ _rotation(xmat[:, 0], -vertical)
        new_xmat = rotation @ xmat
        new_xmat = _rotation(new_xmat[:, 2], roll) @ new_xmat  # roll about the optical axis
        data = self.physics.data
        data.cam_xpos[self.camera_id] = pivot + rotation @ offset * zoom
        data.cam_xmat[self.camera_id] = new_xmat.ravel()

    def info(self) -> dict[str, Any]:
        """The current pose offsets: ``vertical`` (as applied), ``horizontal``, ``roll`` (radians), ``zoom``."""
        return {
            "scale": self.scale,
            "dynamic": self.dynamic,
            "vertical": self.vertical,
            "horizontal": float(self.position[1]),
            "roll": float(self.position[2]),
            "zoom": float(self.position[3]),
        }


@dataclass(frozen=True)
class SceneAxesSpec:
    """The colour and camera arguments of :func:`~sb3_dbc.envs.dmc.make_dmc_env`, checked once.

    :param color_scale: largest colour offset per channel, in [0, 1]; 0: no colour distraction.
    :param color_dynamic: random-walk the colours every step.
    :param color_floor: also recolour the floor (the world body's planes).
    :param camera_scale: camera difficulty scale, in [0, 1]; 0: the stock camera.
    :param camera_dynamic: random-walk the camera every step.
    """

    color_scale: float = 0.0
    color_dynamic: bool = False
    color_floor: bool = False
    camera_scale: float = 0.0
    camera_dynamic: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalised values are set once, here
        set_(self, "color_scale", check_number("color_scale", self.color_scale, 0.0, 1.0))
        set_(self, "camera_scale", check_number("camera_scale", self.camera_scale, 0.0, 1.0))
        for name in ("color_dynamic", "color_floor", "camera_dynamic"):
            set_(self, name, check_bool(name, getattr(self, name)))

    @property
    def active(self) -> bool:
        """Some axis is on."""
        return self.color_scale > 0.0 or self.camera_scale > 0.0

    def build(self, physics: Physics, camera_id: int, domain: str) -> list[tuple[str, Any]]:
        """The distractions that are on, as ``(axis name, distraction)`` pairs."""
        axes: list[tuple[str, Any]] = []
        if self.color_scale > 0.0:
            axes.append(("color", ColorDistraction(physics, self.color_scale, self.color_dynamic, self.color_floor)))
        if self.camera_scale > 0.0:
            upper = keeps_upper_quadrant(domain)
            axes.append(("camera", CameraDistraction(physics, camera_id, self.camera_scale, self.camera_dynamic, upper)))
        return axes


#: The keyword arguments of ``make_dmc_env`` that make up a :class:`SceneAxesSpec`.
SCENE_AXIS_ARGUMENTS = tuple(f.name for f in fields(SceneAxesSpec))


class SceneDistraction(gym.Wrapper):
    """Apply colour and camera distractions after every reset and step, before the pixel wrapper renders.

    Sits between :class:`~sb3_dbc.envs.wrappers.FlattenDmcState` and
    :class:`~sb3_dbc.envs.wrappers.DmcPixelObservation`. ``info["distraction"]`` holds each axis's
    :meth:`ColorDistraction.info` or :meth:`CameraDistraction.info` under its name (``"color"``, ``"camera"``).

    :param env: environment whose ``unwrapped.physics`` the axes were built on.
    :param axes: ``(name, distraction)`` pairs, e.g. from :meth:`SceneAxesSpec.build`.
    :param seed: seed of the axes' generators (None: fresh entropy); ``reset(seed=...)`` reseeds them.
    """

    def __init__(self, env: gym.Env, axes: list[tuple[str, Any]], seed: int | None = None) -> None:
        super().__init__(env)
        self.axes = list(axes)
        self._rngs = self._make_rngs(seed)

    def _make_rngs(self, seed: int | None) -> dict[str, np.random.Generator]:
        return {name: np.random.default_rng(None if seed is None else [seed, _AXIS_SALTS[name]]) for name, _ in self.axes}

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["distraction"] = {name: axis.info() for name, axis in self.axes}
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rngs = self._make_rngs(seed)
        for name, axis in self.axes:
            axis.reset(self._rngs[name])
        return obs, self._info(info)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        for _, axis in self.axes:
            axis.step()
        return obs, reward, terminated, truncated, self._info(info)
