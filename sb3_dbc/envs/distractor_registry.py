"""The distractor kinds, and the distractor arguments of every env builder as one validated spec.

Every env family (:func:`~sb3_dbc.envs.dmc.make_dmc_env`, :func:`~sb3_dbc.envs.highway.make_highway_env`) takes
the fields of :class:`DistractorSpec` as keyword arguments (:data:`DISTRACTOR_ARGUMENTS`, with the spec's defaults):
``distractor`` by name, the others through ``**distractor_options``, which it forwards to :func:`distractor_spec`
unread. The spec checks them once, and builds the background with :meth:`DistractorSpec.build` at the frame size of
the env. A new field of :class:`DistractorSpec` is therefore accepted by every builder without touching them.

:data:`DISTRACTOR_KINDS` lists the accepted ``distractor`` values. Each :class:`DistractorKind` names the
background classes it builds, the ``distractor_kwargs`` it accepts and its builder. Everything that names
distractor kinds reads this registry: the env builders, the ``sb3_dbc/<domain>-<task>-<kind>-v0`` env ids
(:mod:`sb3_dbc.envs.registration`), the gallery presets and the invariance tools. A new kind is a
:class:`~sb3_dbc.envs.distractors.BackgroundSource` subclass plus one entry in :data:`DISTRACTOR_KINDS`.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from sb3_dbc.common.checks import (
    ArgumentTypeError,
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_number,
    close_match_hint,
)
from sb3_dbc.envs.distractors import DEFAULT_PHOTOS, BackgroundSource, IdealGasBackground, PhotoPanBackground
from sb3_dbc.envs.video import DEFAULT_CLIPS, VideoBackground, bundled_clip_files, find_video_files

__all__ = [
    "DISTRACTORS",
    "DISTRACTOR_ARGUMENTS",
    "DISTRACTOR_KINDS",
    "DistractorKind",
    "DistractorSpec",
    "VIDEO_SOURCES",
    "background_kinds",
    "distractor_spec",
]


@dataclass(frozen=True)
class DistractorKind:
    """One accepted value of ``distractor``: what it builds and which options it takes.

    :param name: the ``distractor`` value, e.g. ``"ideal_gas"``.
    :param summary: one line on what the background shows.
    :param background_classes: the classes :attr:`build` makes (empty: the kind adds no background).
    :param kwargs: the keys accepted in ``distractor_kwargs``; with video files given (``takes_video_files``
        kinds) none are, the files' options being ``video_max_frames`` and ``video_cache_mb``, and without them those
        of the ``video_source`` (:data:`VIDEO_SOURCES`).
    :param build: ``build(spec, height, width)`` returns the background source at the frame size, or None.
    :param takes_video_files: the kind accepts ``video_dir`` / ``video_files``.
    :param gallery_regions: the ``background`` regions the gallery shows it behind, one row each.
    """

    name: str
    summary: str
    background_classes: tuple[type[BackgroundSource], ...]
    kwargs: tuple[str, ...]
    build: Callable[[DistractorSpec, int, int], BackgroundSource | None]
    takes_video_files: bool = False
    gallery_regions: tuple[str, ...] = ("sky",)

    @property
    def has_background(self) -> bool:
        """The kind replaces the scene's background (every kind but ``"none"``)."""
        return bool(self.background_classes)


def _build_none(spec: DistractorSpec, height: int, width: int) -> None:
    return None


def _build_ideal_gas(spec: DistractorSpec, height: int, width: int) -> BackgroundSource:
    return IdealGasBackground(height, width, grayscale=spec.grayscale_background, **spec.distractor_kwargs)


def _build_video(spec: DistractorSpec, height: int, width: int) -> BackgroundSource:
    count = spec.video_count
    options = dict(spec.distractor_kwargs)
    if spec.video_source == "photo_pans":
        if count is not None:
            options["photos"] = tuple(options.get("photos", DEFAULT_PHOTOS))[:count]
        return PhotoPanBackground(height, width, grayscale=spec.grayscale_background, **options)
    if spec.video_source == "clips":
        files = bundled_clip_files(options.get("clips", DEFAULT_CLIPS))
    else:
        files = find_video_files(spec.video_dir) if spec.video_dir is not None else list(spec.video_files or ())
    if count is not None:
        files = files[:count]  # the first ones, in the given (clips, video_files) or sorted (video_dir) order
    return VideoBackground(
        height,
        width,
        files,
        grayscale=spec.grayscale_background,
        max_frames=spec.video_max_frames,
        cache_mb=spec.video_cache_mb,
    )


#: Where ``distractor="video"`` takes its frames when no ``video_dir`` / ``video_files`` is given
#: (``video_source=...``), with the ``distractor_kwargs`` each accepts: real clips bundled offline (the default), or
#: pans over bundled photographs (the stand-in used before the clips).
VIDEO_SOURCES: dict[str, tuple[str, ...]] = {"clips": ("clips",), "photo_pans": PhotoPanBackground.KWARGS}


#: The accepted ``distractor`` values, in the order the docs, env ids and gallery list them.
DISTRACTOR_KINDS: dict[str, DistractorKind] = {
    kind.name: kind
    for kind in (
        DistractorKind("none", "the stock scene", (), (), _build_none),
        DistractorKind(
            "ideal_gas",
            "the paper's simple distractors: discs moving like an ideal gas, simulated live",
            (IdealGasBackground,),
            IdealGasBackground.KWARGS,
            _build_ideal_gas,
        ),
        DistractorKind(
            "video",
            "natural video: real clips bundled offline (video_source='clips', the default), the user's files "
            "(video_dir / video_files), or pans over bundled photographs (video_source='photo_pans')",
            (VideoBackground, PhotoPanBackground),
            tuple(key for keys in VIDEO_SOURCES.values() for key in keys),
            _build_video,
            takes_video_files=True,
            gallery_regions=("sky", "sky_floor"),
        ),
    )
}

#: Accepted ``distractor`` names.
DISTRACTORS = tuple(DISTRACTOR_KINDS)


def background_kinds() -> tuple[str, ...]:
    """The names of the kinds that replace the background (all but ``"none"``)."""
    return tuple(name for name, kind in DISTRACTOR_KINDS.items() if kind.has_background)


def _video_file_kinds() -> tuple[str, ...]:
    return tuple(name for name, kind in DISTRACTOR_KINDS.items() if kind.takes_video_files)


@dataclass(frozen=True)
class DistractorSpec:
    """The distractor arguments of an env builder, checked once (same names, meanings and defaults).

    :param distractor: a key of :data:`DISTRACTOR_KINDS` (``"none"``: the stock scene).
    :param video_dir: with ``"video"``: a folder (searched recursively) or a glob pattern of video files.
    :param video_files: with ``"video"``: an explicit list of files instead of ``video_dir``. With neither, the
        frames come from ``video_source``.
    :param video_source: with ``"video"`` and no video files: ``"clips"`` (real video clips bundled offline,
        :data:`~sb3_dbc.envs.video.BUNDLED_CLIPS`; ``distractor_kwargs={"clips": [...]}`` picks some) or
        ``"photo_pans"`` (pans over photographs bundled with scikit-image; ``distractor_kwargs`` ``photos``,
        ``shot_steps``, ``zoom_range``). None, the default: ``"clips"``, or ``"photo_pans"`` when
        ``distractor_kwargs`` name photo-pan options (so configs written before the clips keep their meaning).
    :param grayscale_background: show the distractor in grey (the paper) rather than colour.
    :param distractor_kwargs: options of the background class (see :attr:`DistractorKind.kwargs`).
    :param video_max_frames: frames kept per video file.
    :param video_cache_mb: memory budget, MiB, of the decoded video frames over all files.
    :param video_count: with ``"video"``: use only the first this many videos, clips or photographs, as the
        Distracting Control Suite's levels do (easy 4, medium 8); None: all of them.
    :raises ValueError: an unknown kind or option, an out-of-range value, or video files with a kind that takes
        none (:class:`~sb3_dbc.common.checks.ArgumentTypeError`, also a ``TypeError``, for a wrong type).
    """

    distractor: str = "none"
    video_dir: str | os.PathLike | None = None
    video_files: Sequence[str] | None = None
    video_source: str | None = None
    grayscale_background: bool = True
    distractor_kwargs: Mapping[str, Any] | None = None
    video_max_frames: int = 1000
    video_cache_mb: float = 512.0
    video_count: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalised values are set once, here
        kind = DISTRACTOR_KINDS[check_choice("distractor", self.distractor, DISTRACTOR_KINDS)]
        set_(self, "grayscale_background", check_bool("grayscale_background", self.grayscale_background))
        set_(self, "video_max_frames", check_int("video_max_frames", self.video_max_frames, 1))
        set_(self, "video_cache_mb", check_number("video_cache_mb", self.video_cache_mb, 0, low_open=True))
        if not kind.takes_video_files and (self.video_dir is not None or self.video_files is not None):
            accepted = " or ".join(f"distractor={name!r}" for name in _video_file_kinds())
            raise ValueError(
                f"video_dir / video_files are only used with {accepted}, got distractor={self.distractor!r} "
                f"(video_dir={self.video_dir!r}, video_files={self.video_files!r})"
            )
        if self.video_count is not None:
            if not kind.takes_video_files:
                accepted = " or ".join(f"distractor={name!r}" for name in _video_file_kinds())
                raise ValueError(
                    f"video_count is only used with {accepted}, got distractor={self.distractor!r} "
                    f"(video_count={self.video_count!r})"
                )
            set_(self, "video_count", check_int("video_count", self.video_count, 1, why=" or None (all videos)"))
        if self.video_dir is not None and self.video_files is not None:
            raise ValueError(
                f"Give either video_dir or video_files, not both (got video_dir={self.video_dir!r} and "
                f"video_files={self.video_files!r})"
            )
        if self.video_files is not None:
            if isinstance(self.video_files, (str, os.PathLike)) or not isinstance(self.video_files, Sequence):
                raise ArgumentTypeError(
                    f"video_files must be a list of paths, got {self.video_files!r} ({type(self.video_files).__name__}); "
                    "use video_dir for a folder or a glob pattern"
                )
            set_(self, "video_files", tuple(self.video_files))
        options = {} if self.distractor_kwargs is None else self.distractor_kwargs
        if self.video_source is not None:
            if not kind.takes_video_files or self.has_video_files:
                accepted = " or ".join(f"distractor={name!r}" for name in _video_file_kinds())
                raise ValueError(
                    f"video_source picks the frames of {accepted} without video_dir / video_files, got "
                    f"video_source={self.video_source!r} with distractor={self.distractor!r}"
                    + (" and video files (leave video_source out)" if self.has_video_files else "")
                )
            check_choice("video_source", self.video_source, VIDEO_SOURCES)
        elif kind.takes_video_files and not self.has_video_files:
            photo_pans = isinstance(options, Mapping) and any(key in options for key in VIDEO_SOURCES["photo_pans"])
            set_(self, "video_source", "photo_pans" if photo_pans else "clips")
        if self.has_video_files:
            # The files' own options are separate arguments: no distractor_kwargs apply.
            files = "with video files (use video_max_frames, video_cache_mb)"
            check_keys(f"distractor_kwargs for distractor={kind.name!r} {files}", options, ())
        elif self.video_source is not None:
            source = f" with video_source={self.video_source!r}"
            check_keys(f"distractor_kwargs for distractor={kind.name!r}{source}", options, VIDEO_SOURCES[self.video_source])
        else:
            check_keys(f"distractor_kwargs for distractor={kind.name!r}", options, kind.kwargs)
        set_(self, "distractor_kwargs", dict(options))

    @property
    def kind(self) -> DistractorKind:
        """The registry entry of :attr:`distractor`."""
        return DISTRACTOR_KINDS[self.distractor]

    @property
    def has_video_files(self) -> bool:
        """``video_dir`` or ``video_files`` is given."""
        return self.video_dir is not None or self.video_files is not None

    def build(self, height: int, width: int) -> BackgroundSource | None:
        """Make the background source at the frame size (None for ``"none"``); opens and checks video files."""
        return self.kind.build(self, height, width)


#: The keyword arguments of the env builders that make up a :class:`DistractorSpec`.
DISTRACTOR_ARGUMENTS = tuple(f.name for f in fields(DistractorSpec))


def distractor_spec(builder: Callable[..., Any], distractor: str, distractor_options: Mapping[str, Any]) -> DistractorSpec:
    """The checked :class:`DistractorSpec` of an env builder's ``distractor`` and ``**distractor_options``.

    :param builder: the env builder (its own keyword arguments are named in the message of an unknown key).
    :param distractor: the builder's ``distractor``.
    :param distractor_options: the builder's other keyword arguments: fields of :class:`DistractorSpec`.
    :return: the spec.
    :raises ArgumentTypeError: a key that is not a field of the spec (a misspelt argument of the builder).
    :raises ValueError: a bad value (see :class:`DistractorSpec`).
    """
    unknown = sorted(set(distractor_options) - set(DISTRACTOR_ARGUMENTS))
    if unknown:
        parameters = inspect.signature(builder).parameters.values()
        own = [p.name for p in parameters if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        accepted = sorted({*own, *DISTRACTOR_ARGUMENTS})
        name = unknown[0]
        raise ArgumentTypeError(
            f"{builder.__name__}: unknown env keyword argument {name!r}{close_match_hint(name, accepted)}; "
            f"accepted: {', '.join(accepted)}"
        )
    return DistractorSpec(distractor=distractor, **distractor_options)
