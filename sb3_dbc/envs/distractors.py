"""Distractor backgrounds: moving images shown behind the agent.

A background source produces one frame per agent step, already at the observation size and in
uint8, so that compositing it into a rendered frame is a single masked copy. Sources draw all
their randomness from the generator passed to :meth:`BackgroundSource.reset`, which the pixel
wrapper seeds from the environment seed: the same seed gives the same backgrounds.

Sources here:

* :class:`IdealGasBackground` ("ideal_gas", the paper's "simple distractors"): discs moving
  like an ideal gas, simulated live (not a pre-rendered file);
* :class:`PhotoPanBackground` (``video_source="photo_pans"``): slow pans and zooms over
  photographs bundled with scikit-image, the offline stand-in for natural video before the clips;
* :class:`~sb3_dbc.envs.video.VideoBackground` (in :mod:`sb3_dbc.envs.video`): video files, the
  real clips bundled offline (the default of "video") or the user's, e.g. Kinetics "driving_car"
  as in the paper.

:class:`StaticBackground` holds any source still: the first frame of each episode for the whole episode (the
Distracting Control Suite's static backgrounds; ``make_dmc_env(background_dynamic=False)``).

With ``grayscale=True`` (the paper shows its backgrounds in grey) a source returns
``(H, W, 1)`` frames, broadcast over the three colour channels when composited.
"""

from __future__ import annotations

import abc
import copy
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_dbc.common.checks import check_int, check_number

# OpenCV (cv2) is imported where it is used: `import sb3_dbc` reads this module's names to register the env ids.


def _copied(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, np.random.Generator):
        return copy.deepcopy(value)
    return value


def to_background_frame(rgb: np.ndarray, grayscale: bool) -> np.ndarray:
    """Convert an ``(H, W, 3)`` uint8 RGB image to a background frame.

    :param rgb: RGB image, uint8.
    :param grayscale: if True return the luma as ``(H, W, 1)``, else the RGB image unchanged.
    :return: ``(H, W, 1)`` or ``(H, W, 3)`` uint8 array.
    """
    if not grayscale:
        return rgb
    import cv2

    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)[..., None]


class BackgroundSource(abc.ABC):
    """A stream of background frames, one per agent step.

    :param height: frame height in pixels.
    :param width: frame width in pixels.
    :param grayscale: produce grey ``(H, W, 1)`` frames instead of RGB ``(H, W, 3)``.
    """

    def __init__(self, height: int, width: int, grayscale: bool) -> None:
        self.height = int(height)
        self.width = int(width)
        self.grayscale = bool(grayscale)

    @property
    def channels(self) -> int:
        """1 for grey frames, 3 for RGB frames."""
        return 1 if self.grayscale else 3

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """Start a new episode and return its first frame.

        :param rng: the generator to draw this episode's randomness from.
        :return: ``(H, W, channels)`` uint8 frame, valid until the next call (do not modify it).
        """

    @abc.abstractmethod
    def step(self) -> np.ndarray:
        """Advance by one agent step and return the new frame (same contract as :meth:`reset`)."""

    def close(self) -> None:  # noqa: B027 (optional hook, nothing to release by default)
        """Release resources (files, caches)."""

    def get_state(self) -> dict[str, Any]:
        """A snapshot of the stream's position, for :meth:`set_state`: the attributes, with arrays and generators
        copied and other objects (caches, file lists, wrapped sources) shared. Re-rendering tools use it to leave an
        env's background where it was (:func:`~sb3_dbc.analysis.probes.render_probe`)."""
        return {name: _copied(value) for name, value in vars(self).items()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Go back to a snapshot of :meth:`get_state` (the next :meth:`step` continues from there)."""
        vars(self).update({name: _copied(value) for name, value in state.items()})


class StaticBackground(BackgroundSource):
    """One frame per episode: the first frame of each episode of ``source``, held for the whole episode.

    Each episode draws a new first frame (the source's :meth:`~BackgroundSource.reset` with the episode's
    generator), so the background changes between episodes and never within one.

    :param source: the background source to hold still (owned afterwards: closed with this one).
    """

    def __init__(self, source: BackgroundSource) -> None:
        if not isinstance(source, BackgroundSource):
            raise TypeError(f"StaticBackground needs a BackgroundSource, got {source!r} ({type(source).__name__})")
        super().__init__(source.height, source.width, source.grayscale)
        self.source = source
        self._frame: np.ndarray | None = None

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        self._frame = np.array(self.source.reset(rng), copy=True)  # the source may reuse its buffer
        return self._frame

    def step(self) -> np.ndarray:
        if self._frame is None:
            raise RuntimeError("StaticBackground.step() called before reset().")
        return self._frame

    def close(self) -> None:
        self.source.close()


class IdealGasBackground(BackgroundSource):
    """Discs moving like an ideal gas: the paper's "simple distractors".

    ``n_discs`` discs with no interaction between them (they pass through each other), in the
    unit box: positions uniform in ``[0, 1]^2`` and velocities uniform in ``[-1, 1]^2`` at the
    start of every episode, Euler steps of ``dt`` (``steps_per_frame`` of them per agent step),
    reflection at the walls. The box is drawn at the full frame size; each disc has a fixed
    colour from matplotlib's viridis colormap (evenly spaced), on black.

    :param height: frame height in pixels.
    :param width: frame width in pixels.
    :param grayscale: show the discs in grey (as the paper does) instead of colour.
    :param n_discs: number of discs (10 in the paper).
    :param radius: disc radius as a fraction of the box side (0.05: about 4 px at 84x84).
    :param dt: simulation time step (0.01, as the authors).
    :param steps_per_frame: simulation steps per agent step (1: one frame per step, as the authors' video).
    """

    #: Keys accepted in ``distractor_kwargs`` for "ideal_gas".
    KWARGS = ("n_discs", "radius", "dt", "steps_per_frame")

    def __init__(
        self,
        height: int,
        width: int,
        grayscale: bool = True,
        n_discs: int = 10,
        radius: float = 0.05,
        dt: float = 0.01,
        steps_per_frame: int = 1,
    ) -> None:
        super().__init__(height, width, grayscale)
        self.n_discs = check_int("n_discs", n_discs, 1, 1000)
        self.radius = check_number("radius", radius, 0.0, 0.5, low_open=True, why=" (fraction of the box side)")
        self.dt = check_number("dt", dt, 0.0, low_open=True)
        self.steps_per_frame = check_int("steps_per_frame", steps_per_frame, 1)

        import cv2
        from matplotlib import colormaps  # imported lazily: only this distractor needs it

        rgba = colormaps["viridis"](np.linspace(0.0, 1.0, self.n_discs))
        colours = np.round(rgba[:, :3] * 255.0).astype(np.uint8)
        if self.grayscale:
            colours = cv2.cvtColor(colours[None], cv2.COLOR_RGB2GRAY).reshape(-1, 1)
        self._colours = [tuple(int(c) for c in colour) for colour in colours]
        # cv2 draws with sub-pixel centres given as fixed-point integers with this many fraction bits.
        self._shift = 4
        self._scale = np.array([self.width - 1, self.height - 1], dtype=np.float64) * (1 << self._shift)
        self._radius_px = int(round(self.radius * min(self.height, self.width) * (1 << self._shift)))
        self._canvas = np.zeros((self.height, self.width, self.channels), dtype=np.uint8)
        self.positions = np.zeros((self.n_discs, 2))
        self.velocities = np.zeros((self.n_discs, 2))

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        self.positions = rng.uniform(0.0, 1.0, size=(self.n_discs, 2))
        self.velocities = rng.uniform(-1.0, 1.0, size=(self.n_discs, 2))
        return self._draw()

    def step(self) -> np.ndarray:
        for _ in range(self.steps_per_frame):
            self.positions += self.dt * self.velocities
            # Elastic reflection at the walls of the unit box: mirror the position, flip the velocity.
            low = self.positions < 0.0
            high = self.positions > 1.0
            self.positions[low] = -self.positions[low]
            self.positions[high] = 2.0 - self.positions[high]
            self.velocities[low | high] *= -1.0
        return self._draw()

    def _draw(self) -> np.ndarray:
        import cv2

        canvas = self._canvas
        canvas.fill(0)
        centres = np.round(self.positions * self._scale).astype(np.int64)
        for (x, y), colour in zip(centres, self._colours, strict=True):
            cv2.circle(
                canvas, (int(x), int(y)), self._radius_px, colour, thickness=-1, lineType=cv2.LINE_AA, shift=self._shift
            )
        return canvas


#: Photographs bundled with scikit-image (no download needed) used by :class:`PhotoPanBackground`.
DEFAULT_PHOTOS = (
    "astronaut",
    "chelsea",
    "coffee",
    "rocket",
    "hubble_deep_field",
    "immunohistochemistry",
    "grass",
    "gravel",
    "brick",
    "camera",
    "moon",
    "coins",
    "clock",
)
#: The benchmarks' split of :data:`DEFAULT_PHOTOS` into a training set (the first half) and a held-out set (the rest),
#: for training under natural video and scoring or evaluating under backgrounds no training env shows.
TRAIN_PHOTOS: tuple[str, ...] = DEFAULT_PHOTOS[: len(DEFAULT_PHOTOS) // 2]
HELD_OUT_PHOTOS: tuple[str, ...] = DEFAULT_PHOTOS[len(DEFAULT_PHOTOS) // 2 :]


def load_photo(name: str) -> np.ndarray:
    """Load one of scikit-image's bundled photographs as an ``(H, W, 3)`` uint8 RGB array.

    :param name: a function name of :mod:`skimage.data`, e.g. "astronaut".
    """
    import skimage.data  # imported lazily: only the photo pans need it

    loader = getattr(skimage.data, name, None)
    if loader is None or not callable(loader):
        raise ValueError(f"Unknown photo {name!r}: not in skimage.data; the photo pans default to {', '.join(DEFAULT_PHOTOS)}")
    try:
        image = np.asarray(loader())
    except Exception as error:  # e.g. images that need an optional download (pooch)
        raise ValueError(f"Photo {name!r} of skimage.data cannot be loaded offline: {error}") from error
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    if image.dtype != np.uint8:
        raise ValueError(f"Photo {name!r} has dtype {image.dtype}; expected a uint8 image.")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    return np.ascontiguousarray(image[..., :3])


class PhotoPanBackground(BackgroundSource):
    """Offline natural-looking "video": slow pans and zooms over photographs.

    Used by ``distractor="video", video_source="photo_pans"`` (the offline default before the
    bundled clips, :data:`~sb3_dbc.envs.video.BUNDLED_CLIPS`). The stream is a sequence of shots;
    each shot picks a random photograph and a random straight camera path between two views (view
    centre anywhere in the photograph, zoom in ``zoom_range``: 1 shows a square of the
    photograph's short side) and moves along it with smooth easing over a random number of steps
    in ``shot_steps``; then it cuts to the next shot. Each episode starts a new shot. Everything is
    drawn from the episode's generator.

    :param height: frame height in pixels.
    :param width: frame width in pixels.
    :param grayscale: grey frames (paper) or RGB.
    :param photos: names of :mod:`skimage.data` photographs (default :data:`DEFAULT_PHOTOS`); give
        disjoint lists to a training and an evaluation env for a train/eval split.
    :param shot_steps: (min, max) length of one shot in agent steps.
    :param zoom_range: (min, max) zoom factor, >= 1.
    """

    #: Keys accepted in ``distractor_kwargs`` for ``video_source="photo_pans"``.
    KWARGS = ("photos", "shot_steps", "zoom_range")

    def __init__(
        self,
        height: int,
        width: int,
        grayscale: bool = True,
        photos: Sequence[str] = DEFAULT_PHOTOS,
        shot_steps: tuple[int, int] = (100, 300),
        zoom_range: tuple[float, float] = (1.0, 2.5),
    ) -> None:
        super().__init__(height, width, grayscale)
        if isinstance(photos, str) or len(photos) == 0:
            raise ValueError(f"photos must be a non-empty list of skimage.data names, got {photos!r}.")
        low_steps, high_steps = shot_steps
        if not 1 <= low_steps <= high_steps:
            raise ValueError(f"shot_steps must be (min, max) with 1 <= min <= max, got {shot_steps!r}.")
        low_zoom, high_zoom = zoom_range
        if not 1.0 <= low_zoom <= high_zoom:
            raise ValueError(f"zoom_range must be (min, max) with 1 <= min <= max, got {zoom_range!r}.")
        self.photo_names = tuple(photos)
        self.shot_steps = (int(low_steps), int(high_steps))
        self.zoom_range = (float(low_zoom), float(high_zoom))
        # Downscale each photograph once so that its short side is twice the frame's long side:
        # enough detail for the zooms and a cheap warp per step.
        import cv2

        target = 2 * max(self.height, self.width)
        self._photos = []
        for name in self.photo_names:
            image = to_background_frame(load_photo(name), self.grayscale)
            scale = target / min(image.shape[:2])
            if scale < 1.0:
                size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
                image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            if image.ndim == 2:
                image = image[..., None]
            self._photos.append(np.ascontiguousarray(image))
        self._rng: np.random.Generator | None = None
        self._frame = np.zeros((self.height, self.width, self.channels), dtype=np.uint8)
        self._photo = self._photos[0]
        self._start = np.zeros(3)
        self._end = np.zeros(3)
        self._length = 1
        self._t = 0

    def _random_view(self, photo: np.ndarray) -> np.ndarray:
        """A random view (centre x, centre y, crop side in source pixels) that fits in the photo."""
        assert self._rng is not None
        h, w = photo.shape[:2]
        zoom = self._rng.uniform(*self.zoom_range)
        side = min(h, w) / zoom
        aspect = self.width / self.height
        half_w = 0.5 * side * max(aspect, 1.0)
        half_h = 0.5 * side / min(aspect, 1.0)
        half_w, half_h = min(half_w, w / 2), min(half_h, h / 2)
        cx = self._rng.uniform(half_w, w - half_w)
        cy = self._rng.uniform(half_h, h - half_h)
        return np.array([cx, cy, side])

    def _new_shot(self) -> None:
        assert self._rng is not None
        self._photo = self._photos[int(self._rng.integers(len(self._photos)))]
        self._start = self._random_view(self._photo)
        self._end = self._random_view(self._photo)
        self._length = int(self._rng.integers(self.shot_steps[0], self.shot_steps[1] + 1))
        self._t = 0

    def _draw(self) -> np.ndarray:
        import cv2

        s = self._t / max(self._length - 1, 1)
        s = s * s * (3.0 - 2.0 * s)  # smoothstep easing: the camera accelerates and slows down gently
        cx, cy, side = (1.0 - s) * self._start + s * self._end
        # Affine map from output pixels to the source: scale by side / size, centred on (cx, cy).
        scale = side / min(self.height, self.width)
        matrix = np.array(
            [[scale, 0.0, cx - scale * (self.width - 1) / 2.0], [0.0, scale, cy - scale * (self.height - 1) / 2.0]]
        )
        out = cv2.warpAffine(
            self._photo,
            matrix,
            (self.width, self.height),
            dst=self._frame if self.channels == 3 else None,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REFLECT,
        )
        if out.ndim == 2:  # cv2 drops a single channel axis
            self._frame[..., 0] = out
        return self._frame

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        self._rng = rng
        self._new_shot()
        return self._draw()

    def step(self) -> np.ndarray:
        if self._rng is None:
            raise RuntimeError("PhotoPanBackground.step() called before reset().")
        self._t += 1
        if self._t >= self._length:
            self._new_shot()
        return self._draw()
