"""Top-down pixels of a highway-env scene: the camera, and the observation wrapper that paints and composites.

:class:`HighwayCamera` draws the scene centred on the ego with highway-env's drawing functions and gives the exact
mask of the off-road pixels; :class:`HighwayPixelObservation` turns each agent step into one such frame, with random
vehicle colours per episode and a distractor background outside the road.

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

highway-env (and pygame) are optional (``pip install "sb3-dbc[driving]"``): :func:`import_highway_env` imports them
when a camera is made, with a message saying how to install them.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from sb3_dbc.envs.distractors import BackgroundSource
from sb3_dbc.envs.wrappers import CompositedPixelObservation

if TYPE_CHECKING:  # highway-env is optional: only for type hints
    from highway_env.envs.common.abstract import AbstractEnv

__all__ = ["INSTALL_HINT", "HighwayCamera", "HighwayPixelObservation", "import_highway_env"]

#: Message of the ImportError raised when highway-env is missing.
INSTALL_HINT = 'The driving env needs highway-env: pip install "sb3-dbc[driving]" (or pip install highway-env).'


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
