"""Highway driving from pixels with task-irrelevant visual detail: a stand-in for the paper's CARLA task.

The paper's third experiment drives a car along CARLA's Town04 highway among 20 other vehicles,
with the reward ``r = v_ego . u_highway * dt - 1e-4 * impulse - 1 * |steer|`` (progress along the
highway in metres, minus the collision impulse in N s, minus the steering magnitude), and reports
over 100 episodes: success rate at 100 m, distance, crash intensity, average steer, average brake.
A CARLA server cannot be installed here, so :func:`make_highway_env` builds the same experiment on
`highway-env <https://github.com/Farama-Foundation/HighwayEnv>`_ (``highway-fast-v0`` settings), which
simulates the traffic in pure Python and draws a top-down view with pygame on the CPU.

The chain (innermost first):

1. highway-env's ``HighwayEnvFast`` with ``ContinuousAction`` (throttle and steering in [-1, 1];
   throttle < 0 brakes; highway-env's ``speed_range`` [0, 40] m/s makes braking stop the car rather than
   reverse it: the speed dips to about -0.5 m/s for a tick, then settles at 0) and one simulator tick per
   ``env.step`` (``policy_frequency = simulation_frequency``);
2. :class:`DrivingReward`: the paper's reward computed each tick from highway-env's state;
3. :class:`~sb3_dbc.envs.wrappers.ActionRepeat`: ``action_repeat`` ticks per agent step, rewards summed;
4. :class:`HighwayPixelObservation`: one top-down render per agent step (:class:`HighwayCamera`), random
   vehicle colours each episode, and a distractor background outside the road (ideal gas or video,
   the same sources as the dm-control envs);
5. :class:`~sb3_dbc.envs.wrappers.ChannelFrameStack`: ``(3 * frame_stack, H, W)`` uint8, oldest first.

Reward and episode (see :class:`DrivingReward`): per tick ``progress - impulse_coef * impulse -
steer_coef * |steer|``. Progress is the ego's longitudinal displacement along the lane it was on, in
metres. highway-env has no collision impulse, so a proxy is used: the impulse of a perfectly inelastic
collision, ``mu * |v_ego - v_other|`` with the reduced mass ``mu = m m / (m + m)`` of two ``vehicle_mass``
(1500 kg) cars and the velocities just before the colliding tick. Town04's highway has barriers;
highway-env's road has none, so with ``offroad_terminal=True`` (default) leaving the road (the ego's
centre beyond the outermost lane edge) counts as hitting a barrier: a crash with impulse ``vehicle_mass *
|lateral speed|`` (a rigid barrier absorbs the momentum across the road). A crash ends the episode with
``terminated=True`` (as highway-env does); the time limit ``duration`` (seconds) ends it with
``truncated=True``.

Metrics in ``info`` after every step (episode totals so far): ``"distance"`` (m), ``"crash_intensity"``
(N s, sum of the impulse proxies), ``"crashed"``, ``"collision"`` ("vehicle", "barrier" or ""), and for
the step's action ``"steer"`` (``|steer|``) and ``"brake"`` (``max(0, -throttle)``), both in [0, 1].
``info["state"]`` is the true state: ``x, y, vx, vy, heading`` of every vehicle, ego first.

Pitfalls of highway-env's own rendering path, and how this module avoids them:

* with ``SDL_VIDEODRIVER=dummy`` (the usual advice for headless pygame) highway-env's ``EnvViewer``
  draws nothing and returns all-black frames without an error. :class:`HighwayCamera` draws with
  highway-env's drawing functions on its own surface and never initialises pygame's display, so no SDL
  video driver is involved; a frame that still comes out all black raises a ``RuntimeError``;
* pygame surfaces are indexed ``(x, y)``: ``pygame.surfarray`` arrays are ``(W, H, 3)``, transposed
  with respect to an image (highway-env's ``GrayscaleObservation`` returns ``W x H`` frames). The
  camera reads pixels row by row (``pygame.image.tobytes``), giving ``(H, W, 3)``: the road runs
  horizontally, the ego drives to the right;
* ``GrayscaleObservation`` stacks frames into a zero-initialised buffer, so the first observations after
  a reset are partly blank. Here the reset frame is rendered after the scene exists and fills the whole
  stack.

highway-env is an optional dependency (``pip install "sb3-dbc[driving]"``); it is imported only when an
env is made, so ``import sb3_dbc`` and the registered id ``"sb3_dbc/highway-v0"`` work without it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_dbc.envs.distractors import BackgroundSource
from sb3_dbc.envs.dmc import (
    ACTION_REPEAT_RANGE,
    DISTRACTORS,
    FRAME_STACK_RANGE,
    RENDER_MODES,
    _check_choice,
    _check_image_size,
    _check_int,
    _make_background,
)
from sb3_dbc.envs.wrappers import ActionRepeat, ChannelFrameStack, CompositedPixelObservation

if TYPE_CHECKING:  # highway-env is optional: only for type hints
    from highway_env.envs.common.abstract import AbstractEnv

#: Gymnasium id registered on ``import sb3_dbc`` (entry point :func:`make_highway_env`).
HIGHWAY_ENV_ID = "sb3_dbc/highway-v0"
#: Message of the ImportError raised when highway-env is missing.
INSTALL_HINT = 'The driving env needs highway-env: pip install "sb3-dbc[driving]" (or pip install highway-env).'
#: Mass of every car for the collision impulse proxy, kg (highway-env has no masses; a mid-size car).
VEHICLE_MASS = 1500.0
#: highway-env config keys that make_highway_env sets itself (its own arguments, or fixed by the design).
RESERVED_CONFIG_KEYS = {
    "observation": "the observation is rendered by HighwayPixelObservation",
    "action": "the action is always ContinuousAction (throttle, steering)",
    "policy_frequency": "one simulator tick per env step; use action_repeat",
    "simulation_frequency": "use simulation_frequency=",
    "lanes_count": "use lanes_count=",
    "vehicles_count": "use vehicles_count=",
    "duration": "use duration=",
    "offroad_terminal": "use offroad_terminal=",
    "screen_width": "use image_size=",
    "screen_height": "use image_size=",
    "scaling": "use view_length=",
    "centering_position": "use ego_position=",
    "offscreen_rendering": "HighwayCamera always renders offscreen",
    "render_agent": "HighwayCamera renders the scene only",
    "show_trajectories": "HighwayCamera does not draw trajectories",
    "real_time_rendering": "HighwayCamera does not display anything",
    "manual_control": "the agent controls the ego vehicle",
}


def import_highway_env() -> Any:
    """Import highway-env (and pygame) or raise an ImportError saying how to install them.

    pygame's greeting is silenced first; the display is never initialised, so ``SDL_VIDEODRIVER`` is
    left alone.

    :return: the ``highway_env`` module.
    """
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import highway_env
        import pygame  # noqa: F401  (highway-env's renderer; checked here for a clear message)
    except ImportError as error:
        raise ImportError(f"{INSTALL_HINT} ({error})") from error
    return highway_env


class HighwayCamera:
    """Top-down view of a highway-env scene centred on the ego vehicle, with an exact background mask.

    Draws with highway-env's own functions (``RoadGraphics``, ``VehicleGraphics``) on a private
    ``WorldSurface`` of the image size, like highway-env's ``EnvViewer.display`` but without pygame's
    display: it works with any ``SDL_VIDEODRIVER`` (``dummy`` included) and without a screen. The road
    runs along the image width; the ego is drawn at ``ego_position`` of the width, mid-height.

    Background mask. highway-env fills the whole surface with one exact colour, ``WorldSurface.GREY``
    (100, 100, 100), and draws the road only as its lane markings: tarmac and verge share that colour.
    The road is found from the lane geometry instead: each lane's polygon (its centre line offset by
    half its width, through highway-env's ``LaneGraphics.draw_ground`` and the same world-to-pixel map as
    the drawing) is filled on a mask surface. A pixel is background iff it is outside every lane polygon
    and still holds exactly the fill colour, i.e. nothing (vehicle, marking) was drawn on it; vehicle
    colours never equal it (see :class:`HighwayPixelObservation`), and pygame draws and rotates without
    anti-aliasing, so no blended edge can match it by accident.

    :param env: the (unwrapped) highway-env environment; its current ``road`` and ``vehicle`` are drawn.
    :param height: image height in pixels.
    :param width: image width in pixels.
    :param view_length: metres of road shown across the image width (sets the pixels per metre).
    :param ego_position: horizontal position of the ego in the image, as a fraction of the width.
    """

    def __init__(self, env: AbstractEnv, height: int, width: int, view_length: float, ego_position: float) -> None:
        import_highway_env()
        import pygame
        from highway_env.road.graphics import LaneGraphics, RoadGraphics, WorldSurface

        self._pygame = pygame
        self._lane_graphics = LaneGraphics
        self._road_graphics = RoadGraphics
        self.env = env
        self.height = int(height)
        self.width = int(width)
        # The surface is (width, height) in pygame's (x, y) convention.
        self.surface = WorldSurface((self.width, self.height), 0, pygame.Surface((self.width, self.height)))
        self.surface.scaling = self.width / float(view_length)
        self.surface.centering_position = [float(ego_position), 0.5]
        self._mask_surface = pygame.Surface((self.width, self.height))
        self.fill_colour = tuple(int(c) for c in WorldSurface.GREY)

    def _to_image(self, surface: Any) -> np.ndarray:
        # tobytes reads row by row (top row first): (H, W, 3) without the (W, H) transpose of surfarray.
        # (pygame < 2.1.3 only has the older name, tostring.)
        to_bytes = getattr(self._pygame.image, "tobytes", None) or self._pygame.image.tostring
        data = to_bytes(surface, "RGB")
        return np.frombuffer(data, dtype=np.uint8).reshape(self.height, self.width, 3).copy()

    def render_rgb(self) -> np.ndarray:
        """Draw the current scene and return it as a new ``(H, W, 3)`` uint8 array.

        :raises RuntimeError: if the frame is all black (nothing was drawn).
        """
        env, surface = self.env, self.surface
        if env.road is None or env.vehicle is None:
            raise gym.error.ResetNeeded("The highway-env scene does not exist yet: call reset() before rendering.")
        surface.move_display_window_to(env.vehicle.position)
        self._road_graphics.display(env.road, surface)
        self._road_graphics.display_road_objects(env.road, surface, offscreen=True)
        self._road_graphics.display_traffic(
            env.road, surface, simulation_frequency=env.config["simulation_frequency"], offscreen=True
        )
        frame = self._to_image(surface)
        if not frame.any():
            raise RuntimeError(
                "highway-env rendered an all-black frame: nothing was drawn. (highway-env's own EnvViewer does this "
                "when SDL_VIDEODRIVER=dummy; HighwayCamera should not: please report this.)"
            )
        return frame

    def road_mask(self) -> np.ndarray:
        """``(H, W)`` bool: pixels inside a lane polygon of the current view (call after :meth:`render_rgb`)."""
        self._mask_surface.fill((0, 0, 0))
        network = self.env.road.network
        for lanes_by_end in network.graph.values():
            for lanes in lanes_by_end.values():
                for lane in lanes:
                    half_width = 0.5 * float(lane.width_at(0.0))
                    self._lane_graphics.draw_ground(
                        lane, self.surface, (255, 255, 255), half_width, draw_surface=self._mask_surface
                    )
        return self._to_image(self._mask_surface)[..., 0] > 0

    def background_mask(self, frame: np.ndarray) -> np.ndarray:
        """``(H, W)`` bool: off-road pixels of ``frame`` (the last :meth:`render_rgb`) that nothing was drawn on."""
        untouched = np.all(frame == np.asarray(self.fill_colour, dtype=np.uint8), axis=-1)
        return untouched & ~self.road_mask()

    def close(self) -> None:
        """Nothing to release: the surfaces are plain pygame memory, and pygame itself belongs to highway-env."""


class DrivingReward(gym.Wrapper):
    """The paper's CARLA reward and driving metrics, computed from highway-env's state each tick.

    ``reward = progress - impulse_coef * impulse - steer_coef * |steer|`` where

    * ``progress``: the ego's longitudinal displacement during the tick along the lane it was on at the
      start of the tick, in metres (the paper's ``v_ego . u_highway * dt``);
    * ``impulse``: a collision impulse proxy, N s, only on the tick where a crash happens: ``mu * |v_ego -
      v_other|`` for each vehicle or object the ego hits (reduced mass ``mu = m_ego m_other / (m_ego +
      m_other)``, ``vehicle_mass`` for every car, an object of infinite mass gives ``mu = m_ego``; velocities
      just before the tick), or, when leaving the road with ``offroad_terminal``, ``vehicle_mass * |lateral
      speed|`` (a barrier);
    * ``steer``: the steering action clipped to [-1, 1].

    Wrap the single-tick highway env (``policy_frequency == simulation_frequency``) so every crash is
    measured at the tick it happens; :class:`~sb3_dbc.envs.wrappers.ActionRepeat` above sums the rewards.
    highway-env's own reward and its ``info["rewards"]`` terms are replaced. See the module docstring for
    the ``info`` keys.

    :param env: a highway-env environment with ``ContinuousAction`` ``[throttle, steering]``.
    :param impulse_coef: weight of the impulse (1e-4 in the paper).
    :param steer_coef: weight of ``|steer|`` (1 in the paper).
    :param vehicle_mass: mass of every car, kg, for the impulse proxy.
    """

    def __init__(self, env: gym.Env, impulse_coef: float = 1e-4, steer_coef: float = 1.0, vehicle_mass: float = VEHICLE_MASS):
        super().__init__(env)
        for name, value in (("impulse_coef", impulse_coef), ("steer_coef", steer_coef)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {value!r}.")
        if isinstance(vehicle_mass, bool) or not isinstance(vehicle_mass, (int, float)) or not vehicle_mass > 0:
            raise ValueError(f"vehicle_mass must be a number > 0 (kg), got {vehicle_mass!r}.")
        space = env.action_space
        if not isinstance(space, spaces.Box) or space.shape != (2,):
            raise ValueError(f"DrivingReward needs the 2-d [throttle, steering] Box action space, got {space}.")
        self.impulse_coef = float(impulse_coef)
        self.steer_coef = float(steer_coef)
        self.vehicle_mass = float(vehicle_mass)
        self.distance = 0.0
        self.crash_intensity = 0.0
        self.collision = ""

    def _state(self) -> np.ndarray:
        hw = self.env.unwrapped
        vehicles = [hw.vehicle] + [v for v in hw.road.vehicles if v is not hw.vehicle]
        return np.array([[v.position[0], v.position[1], *v.velocity, v.heading] for v in vehicles], dtype=np.float64).ravel()

    def _metrics(self, info: dict[str, Any], steer: float, brake: float) -> dict[str, Any]:
        info = dict(info)
        info.pop("rewards", None)  # highway-env's own reward terms: not the reward of this env
        info.update(
            distance=self.distance,
            crash_intensity=self.crash_intensity,
            crashed=bool(self.collision),
            collision=self.collision,
            steer=steer,
            brake=brake,
            state=self._state(),
        )
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.distance = 0.0
        self.crash_intensity = 0.0
        self.collision = ""
        return obs, self._metrics(info, 0.0, 0.0)

    def _collision_impulse(self, ego: Any, before: dict[int, tuple[bool, np.ndarray]], ego_velocity: np.ndarray) -> float:
        """Impulse proxy of the ego's new collisions with vehicles and objects (those newly crashed)."""
        hw = self.env.unwrapped
        impulse = 0.0
        for other in [*hw.road.vehicles, *hw.road.objects]:
            if other is ego or id(other) not in before:
                continue
            was_crashed, velocity = before[id(other)]
            if other.crashed and not was_crashed:
                # A road object (obstacle) does not move: infinite mass, so the reduced mass is the ego's.
                is_vehicle = other in hw.road.vehicles
                mass = self.vehicle_mass / 2.0 if is_vehicle else self.vehicle_mass
                impulse += mass * float(np.linalg.norm(ego_velocity - velocity))
        return impulse

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        hw = self.env.unwrapped
        ego = hw.vehicle
        lane = ego.lane
        s_before = float(lane.local_coordinates(ego.position)[0])
        ego_velocity = ego.velocity.copy()
        was_crashed, was_on_road = bool(ego.crashed), bool(ego.on_road)
        # Crash flags and velocities just before the tick, to find whom the ego hits and how hard.
        before = {id(v): (bool(v.crashed), v.velocity.copy()) for v in [*hw.road.vehicles, *hw.road.objects]}
        throttle, steer = np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[:2], -1.0, 1.0)

        obs, _, terminated, truncated, info = self.env.step(action)

        ego = hw.vehicle
        progress = float(lane.local_coordinates(ego.position)[0]) - s_before
        impulse = 0.0
        if ego.crashed and not was_crashed:
            impulse = self._collision_impulse(ego, before, ego_velocity)
            self.collision = "vehicle"
        elif hw.config["offroad_terminal"] and was_on_road and not ego.on_road:
            # Across-road speed relative to the lane the ego left: the momentum a barrier would stop.
            heading = float(lane.heading_at(s_before))
            lateral_speed = ego_velocity @ np.array([-np.sin(heading), np.cos(heading)])
            impulse = self.vehicle_mass * abs(float(lateral_speed))
            self.collision = "barrier"
        self.distance += progress
        self.crash_intensity += impulse
        reward = progress - self.impulse_coef * impulse - self.steer_coef * abs(float(steer))
        return obs, reward, terminated, truncated, self._metrics(info, abs(float(steer)), max(0.0, -float(throttle)))


class HighwayPixelObservation(CompositedPixelObservation):
    """Replace the observation by a top-down frame with random vehicle colours and a distractor background.

    Each reset draws new colours for the other vehicles (and the ego with ``random_ego_color``), uniform
    over RGB; a colour equal to the road's fill colour (or whose lightened headlight shade is) is drawn
    again, so that the background mask stays exact. With a background source, the off-road pixels
    (:meth:`HighwayCamera.background_mask`) are replaced by the source's frame; road, markings and
    vehicles are never touched. Colours and background use a generator seeded from a child of ``seed``'s
    ``SeedSequence`` (reseeded by ``reset(seed=...)``), independent of highway-env's traffic generator,
    which gets ``seed`` itself: the first ``reset()`` without a seed uses ``seed``.

    Observation: ``Box(0, 255, (3, H, W), uint8)``. ``render()`` (``render_mode="rgb_array"``) returns the
    last observed frame as ``(H, W, 3)``.

    :param env: environment whose ``unwrapped`` is a highway-env environment.
    :param camera: the camera to render with.
    :param background: distractor source (at the camera's size) or None for highway-env's grey.
    :param seed: seed of the traffic (first reset) and of the visual randomness; None: fresh entropy.
    :param random_vehicle_colors: draw the other vehicles' colours at random each episode.
    :param random_ego_color: also draw the ego's colour (by default it keeps highway-env's yellow).
    """

    def __init__(
        self,
        env: gym.Env,
        camera: HighwayCamera,
        background: BackgroundSource | None = None,
        seed: int | None = None,
        random_vehicle_colors: bool = True,
        random_ego_color: bool = False,
    ) -> None:
        super().__init__(env, camera, background)
        from highway_env.vehicle.graphics import VehicleGraphics

        self._lighten = VehicleGraphics.lighten
        self.random_vehicle_colors = bool(random_vehicle_colors)
        self.random_ego_color = bool(random_ego_color)
        self._seed = seed
        self._first_reset = True
        self._rng = self._visual_rng(seed)

    @staticmethod
    def _visual_rng(seed: int | None) -> np.random.Generator:
        # A child of the seed's SeedSequence: gymnasium seeds highway-env with default_rng(seed) itself.
        return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])

    def _random_colour(self) -> tuple[int, int, int]:
        fill = self.camera.fill_colour
        while True:
            colour = tuple(int(c) for c in self._rng.integers(0, 256, size=3))
            if colour != fill and tuple(self._lighten(colour)) != fill:
                return colour  # type: ignore[return-value]

    def _paint_vehicles(self) -> None:
        hw = self.env.unwrapped
        for vehicle in hw.road.vehicles:
            is_ego = vehicle is hw.vehicle
            if self.random_ego_color if is_ego else self.random_vehicle_colors:
                # VehicleGraphics.get_color uses a vehicle's "color" attribute before its class colour.
                vehicle.color = self._random_colour()

    def _background_mask(self, frame: np.ndarray) -> np.ndarray:
        return self.camera.background_mask(frame)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and self._first_reset:
            seed = self._seed
        self._first_reset = False
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = self._visual_rng(seed)
        self._paint_vehicles()
        background_frame = None if self.background is None else self.background.reset(self._rng)
        return self._observe(background_frame), info


def _check_number(name: str, value: Any, low: float, high: float, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__}).")
    if not ((low < value) if low_open else (low <= value)) or not value <= high:
        bracket = "(" if low_open else "["
        raise ValueError(f"{name}={value!r} is out of range: accepted {bracket}{low}, {high}].")
    return float(value)


def _highway_config(
    simulation_frequency: int,
    lanes_count: int,
    vehicles_count: int,
    duration: float,
    offroad_terminal: bool,
    highway_config: dict[str, Any] | None,
) -> dict[str, Any]:
    from highway_env.envs.highway_env import HighwayEnvFast

    extra = dict(highway_config or {})
    for key in extra:
        if key in RESERVED_CONFIG_KEYS:
            raise ValueError(f"highway_config must not set {key!r}: {RESERVED_CONFIG_KEYS[key]}.")
    accepted = sorted(set(HighwayEnvFast.default_config()) - set(RESERVED_CONFIG_KEYS))
    unknown = sorted(set(extra) - set(accepted))
    if unknown:
        raise ValueError(f"Unknown highway_config keys {unknown}; accepted: {', '.join(accepted)}.")
    return {
        **extra,
        # highway-env's observation is not used (the pixel wrapper replaces it): the cheapest one, empty.
        "observation": {"type": "AttributesObservation", "attributes": []},
        # Speed in [0, 40] m/s: negative throttle brakes to a stop instead of reversing (as in CARLA).
        "action": {"type": "ContinuousAction", "speed_range": [0.0, 40.0]},
        "simulation_frequency": simulation_frequency,
        "policy_frequency": simulation_frequency,  # one tick per env.step; ActionRepeat repeats
        "lanes_count": lanes_count,
        "vehicles_count": vehicles_count,
        # highway-env truncates when its time, a float sum of 1 / f per tick, reaches the duration: ten 0.1 s ticks
        # sum to 0.9999999999999999 < 1, one tick too many. Half a tick less gives round(duration * f) ticks.
        "duration": duration - 0.5 / simulation_frequency,
        "offroad_terminal": offroad_terminal,
        "offscreen_rendering": True,
    }


def make_highway_env(
    *,
    image_size: int | Sequence[int] = (64, 128),
    frame_stack: int = 3,
    action_repeat: int = 2,
    seed: int | None = None,
    distractor: str = "none",
    video_dir: str | os.PathLike | None = None,
    video_files: Sequence[str] | None = None,
    grayscale_background: bool = True,
    distractor_kwargs: dict[str, Any] | None = None,
    video_max_frames: int = 1000,
    video_cache_mb: float = 512.0,
    random_vehicle_colors: bool = True,
    random_ego_color: bool = False,
    view_length: float = 60.0,
    ego_position: float = 0.3,
    simulation_frequency: int = 10,
    lanes_count: int = 3,
    vehicles_count: int = 20,
    duration: float = 30.0,
    offroad_terminal: bool = True,
    impulse_coef: float = 1e-4,
    steer_coef: float = 1.0,
    vehicle_mass: float = VEHICLE_MASS,
    highway_config: dict[str, Any] | None = None,
    render_mode: str | None = None,
) -> gym.Env:
    """Make the highway driving task from pixels, with the paper's CARLA reward and distractors.

    Observation: ``Box(0, 255, (3 * frame_stack, H, W), uint8)``, channel-first RGB frames, oldest first,
    the reset frame repeated after a reset: a top-down view centred on the ego, the road along the width.
    Action: ``Box(-1, 1, (2,), float32)``, ``[throttle, steering]`` (throttle < 0 brakes; +-1 is +-5 m/s^2
    and +-45 degrees of steering). Reward, termination and ``info`` keys: see :mod:`sb3_dbc.envs.highway`.
    Default timing: 10 Hz simulator ticks, 2 ticks per agent step (0.2 s, like the paper's 4 CARLA ticks
    of 0.05 s), 30 s episodes (150 agent steps).

    :param image_size: frame side in pixels, or (height, width), in [16, 512]; default (64, 128).
    :param frame_stack: frames per observation, in [1, 16] (3 in the paper).
    :param action_repeat: simulator ticks per agent step, in [1, 32].
    :param seed: seeds the traffic (highway-env's generator, at the first reset), the vehicle colours and
        the distractor; ``reset(seed=...)`` reseeds all of them. None: fresh entropy.
    :param distractor: background outside the road: "none" (highway-env's grey), "ideal_gas" or "video",
        the sources of :func:`sb3_dbc.make_dmc_env` (same ``video_dir``/``video_files``/``distractor_kwargs``).
    :param video_dir: with "video": a folder or glob of video files (e.g. Kinetics "driving_car"); None and
        no ``video_files``: the offline photo-pan default.
    :param video_files: with "video": an explicit list of files instead of ``video_dir``.
    :param grayscale_background: show the distractor in grey (as the paper) rather than colour.
    :param distractor_kwargs: options of the distractor source (see :func:`sb3_dbc.make_dmc_env`).
    :param video_max_frames: frames kept per video file.
    :param video_cache_mb: memory budget, MiB, of the decoded video frames.
    :param random_vehicle_colors: new random colours for the other vehicles every episode (task-irrelevant
        detail); False keeps highway-env's blue.
    :param random_ego_color: also randomise the ego's colour (default: highway-env's yellow).
    :param view_length: metres of road across the image width, in (0, 1000]; default 60 (2.1 px/m at width 128).
    :param ego_position: the ego's horizontal position as a fraction of the width, in [0, 1] (0.3: it sees
        70% of the view ahead).
    :param simulation_frequency: simulator ticks per second, in [1, 100] (highway-fast-v0: 5; default 10).
    :param lanes_count: lanes of the highway, in [1, 10].
    :param vehicles_count: other vehicles, in [0, 200] (20 in the paper).
    :param duration: episode time limit in seconds, in (0, 3600]: an episode lasts ``round(duration *
        simulation_frequency)`` ticks (highway-env's ``config["duration"]`` holds half a tick less, see the code).
    :param offroad_terminal: leaving the road is a crash into a barrier that ends the episode (default);
        False lets the car drive off the road unpenalised, as highway-env does.
    :param impulse_coef: weight of the collision impulse proxy in the reward (1e-4 in the paper).
    :param steer_coef: weight of ``|steer|`` per tick in the reward (1 in the paper).
    :param vehicle_mass: mass of every car for the impulse proxy, kg.
    :param highway_config: other highway-env config entries (e.g. ``{"vehicles_density": 1.5}``); the
        keys set through this function's arguments are refused, unknown keys too.
    :param render_mode: None or "rgb_array" (``render()`` returns the observed RGB frame, ``(H, W, 3)``).
    :return: the wrapped environment.
    :raises ImportError: highway-env is not installed.
    :raises ValueError: an unknown name or an out-of-range value (the message lists what is accepted).
    """
    height, width = _check_image_size(image_size)
    frame_stack = _check_int("frame_stack", frame_stack, FRAME_STACK_RANGE)
    action_repeat = _check_int("action_repeat", action_repeat, ACTION_REPEAT_RANGE)
    if seed is not None:
        seed = _check_int("seed", seed, (0, 2**32 - 1))
    _check_choice("distractor", distractor, DISTRACTORS)
    _check_choice("render_mode", render_mode, RENDER_MODES)
    flags = {
        "grayscale_background": grayscale_background,
        "random_vehicle_colors": random_vehicle_colors,
        "random_ego_color": random_ego_color,
        "offroad_terminal": offroad_terminal,
    }
    for name, flag in flags.items():
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {flag!r}.")
    view_length = _check_number("view_length", view_length, 0.0, 1000.0, low_open=True)
    ego_position = _check_number("ego_position", ego_position, 0.0, 1.0)
    simulation_frequency = _check_int("simulation_frequency", simulation_frequency, (1, 100))
    lanes_count = _check_int("lanes_count", lanes_count, (1, 10))
    vehicles_count = _check_int("vehicles_count", vehicles_count, (0, 200))
    duration = _check_number("duration", duration, 0.0, 3600.0, low_open=True)
    if isinstance(video_max_frames, bool) or not isinstance(video_max_frames, (int, np.integer)) or video_max_frames < 1:
        raise ValueError(f"video_max_frames must be an int >= 1, got {video_max_frames!r}.")
    if not isinstance(video_cache_mb, (int, float)) or not video_cache_mb > 0:
        raise ValueError(f"video_cache_mb must be a number > 0, got {video_cache_mb!r}.")

    import_highway_env()
    config = _highway_config(
        simulation_frequency, lanes_count, vehicles_count, duration, bool(offroad_terminal), highway_config
    )
    # Build the background before the simulator: bad video files fail first.
    background = _make_background(
        distractor,
        height,
        width,
        bool(grayscale_background),
        video_dir,
        video_files,
        video_max_frames,
        video_cache_mb,
        dict(distractor_kwargs or {}),
    )
    from highway_env.envs.highway_env import HighwayEnvFast

    # render_mode=None: highway-env's EnvViewer is never created (HighwayCamera draws instead).
    env: gym.Env = HighwayEnvFast(config=config, render_mode=None)
    env.render_mode = render_mode  # marks the env; the pixel wrapper implements render()
    try:
        env = DrivingReward(env, impulse_coef=impulse_coef, steer_coef=steer_coef, vehicle_mass=vehicle_mass)
    except ValueError:
        env.close()
        raise
    env = ActionRepeat(env, action_repeat)
    camera = HighwayCamera(env.unwrapped, height, width, view_length=view_length, ego_position=ego_position)
    env = HighwayPixelObservation(
        env,
        camera,
        background=background,
        seed=seed,
        random_vehicle_colors=bool(random_vehicle_colors),
        random_ego_color=bool(random_ego_color),
    )
    return ChannelFrameStack(env, frame_stack)


def register_highway_envs() -> list[str]:
    """Register :data:`HIGHWAY_ENV_ID` (idempotent). Does not import highway-env.

    :return: the registered ids.
    """
    if HIGHWAY_ENV_ID not in gym.registry:
        gym.register(id=HIGHWAY_ENV_ID, entry_point="sb3_dbc.envs.highway:make_highway_env", max_episode_steps=None)
    return [HIGHWAY_ENV_ID]
