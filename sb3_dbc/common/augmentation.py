"""Image augmentations of the sampled batch, as pure tensor functions (no module state, torch's RNG).

- ``"shift"``: DrQ's random shift (Kostrikov, Yarats, Fergus, "Image Augmentation Is All You Need: Regularizing
  Deep Reinforcement Learning from Pixels", 2020, https://arxiv.org/abs/2004.13649): pad each image by ``pad``
  pixels, replicating its border, and crop an ``H x W`` window back at a random integer offset, one offset per
  sample.

DrQ also averages over several augmented copies of one batch: the TD target is the mean of the targets of
``target_copies`` (K) independently shifted next observations, and the critic loss sums the losses of ``q_copies``
(M) independently shifted observations against that one target. ``target_copies = q_copies = 1`` (the default) is
one augmented copy of each, as in RAD; DrQ as published uses K = M = 2.

Replicate padding followed by a crop at offset ``(dy, dx)`` in ``[0, 2 pad]`` reads source row
``clamp(i + dy - pad, 0, H - 1)`` and column ``clamp(j + dx - pad, 0, W - 1)``: :func:`random_shift` gathers those
rows and columns directly, so no padded copy is built, every dtype works (uint8 included: integer shifts are exact)
and there is no Python loop over samples.
"""

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from sb3_dbc.common.checks import check_choice, check_int, check_keys

#: Accepted values of ``augmentation`` (besides ``None``: off) and each one's options with their defaults.
AUGMENTATIONS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {"shift": MappingProxyType({"pad": 4, "target_copies": 1, "q_copies": 1})}
)
#: The options of every augmentation that say how many augmented copies of a batch an update uses (DrQ's K and M).
COPY_OPTIONS = ("target_copies", "q_copies")


def shift_images(images: th.Tensor, shifts: th.Tensor, pad: int) -> th.Tensor:
    """Shift each image by its own integer offset, replicating the border (replicate-pad by ``pad``, then crop).

    :param images: images (B, C, H, W), any dtype; all C channels of a sample (e.g. its stacked frames) move together
    :param shifts: crop offsets (B, 2), integers in ``[0, 2 pad]``: ``(dy, dx)``; ``(pad, pad)`` is the identity
    :param pad: padding of each side
    :return: same shape and dtype as ``images``
    """
    if images.ndim != 4:
        raise ValueError(f"shift_images needs images of shape (B, C, H, W), got {tuple(images.shape)}")
    batch, channels, height, width = images.shape
    if shifts.shape != (batch, 2):
        raise ValueError(f"shift_images needs shifts of shape ({batch}, 2), got {tuple(shifts.shape)}")
    offsets = shifts.to(device=images.device, dtype=th.long) - pad
    rows = (th.arange(height, device=images.device) + offsets[:, :1]).clamp_(0, height - 1)  # (B, H)
    cols = (th.arange(width, device=images.device) + offsets[:, 1:]).clamp_(0, width - 1)  # (B, W)
    # One gather over the flattened pixels, its index shared by the channels (an expanded view, no copy): faster
    # than a gather of rows and then of columns with full-size indices (docs/step_profile.md).
    pixels = (rows[:, :, None] * width + cols[:, None, :]).reshape(batch, 1, height * width)
    flat = images.reshape(batch, channels, height * width)
    return flat.gather(2, pixels.expand(batch, channels, height * width)).reshape(batch, channels, height, width)


def random_shift(images: th.Tensor, pad: int = 4, generator: th.Generator | None = None) -> th.Tensor:
    """DrQ's random shift: an independent offset in ``[-pad, pad]`` per sample and axis (torch's RNG, or
    ``generator``), then :func:`shift_images`.

    :param images: images (B, C, H, W), any dtype
    :param pad: largest shift in pixels (DrQ: 4 at 84 x 84); 0 returns the images unchanged
    :param generator: a torch generator (``None``: the global one, which ``seed`` seeds)
    :return: same shape and dtype as ``images``
    """
    pad = check_int("pad", pad, 0)
    if pad == 0:
        return images
    shifts = th.randint(0, 2 * pad + 1, (images.shape[0], 2), device=images.device, generator=generator)
    return shift_images(images, shifts, pad)


def check_augmentation(augmentation: Any, augmentation_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """The options of ``augmentation`` (defaults filled in) after checking both arguments; ``{}`` for ``None``.

    :param augmentation: ``None`` (off) or a key of :data:`AUGMENTATIONS`
    :param augmentation_kwargs: its options (``"shift"``: ``pad``, an integer >= 0; ``target_copies`` and
        ``q_copies``, integers >= 1: DrQ's K and M)
    :raises ValueError: an unknown augmentation or option, a bad value, or options without an augmentation
    """
    if augmentation is None:
        if augmentation_kwargs:
            raise ValueError(f"augmentation_kwargs {dict(augmentation_kwargs)} need an augmentation (accepted: shift)")
        return {}
    check_choice("augmentation", augmentation, AUGMENTATIONS)
    options = dict(augmentation_kwargs or {})
    check_keys(f"augmentation_kwargs for augmentation={augmentation!r}", options, AUGMENTATIONS[augmentation])
    options = {**AUGMENTATIONS[augmentation], **options}
    options["pad"] = check_int("augmentation_kwargs['pad']", options["pad"], 0)
    for name in COPY_OPTIONS:
        options[name] = check_int(f"augmentation_kwargs[{name!r}]", options[name], 1)
    return options


def augment(images: th.Tensor, augmentation: str, options: Mapping[str, Any]) -> th.Tensor:
    """Apply the augmentation named ``augmentation`` (checked by :func:`check_augmentation`) with its options."""
    if augmentation == "shift":
        return random_shift(images, options["pad"])
    raise ValueError(f"Unknown augmentation {augmentation!r}; accepted: {', '.join(AUGMENTATIONS)}")


def image_keys(observation_space: spaces.Space) -> list[str | None]:
    """What an augmentation shifts in observations of ``observation_space``: ``[None]`` (the observation) for image
    observations, the image keys of a Dict observation (vector keys never), ``[]`` for anything else."""
    if isinstance(observation_space, spaces.Dict):
        return [
            key
            for key, sub in observation_space.spaces.items()
            if is_image_space(sub, check_channels=False, normalized_image=True)
        ]
    return [None] if is_image_space(observation_space, check_channels=False, normalized_image=True) else []


def augment_observations(
    observations: th.Tensor | dict[str, th.Tensor], keys: list[str | None], augmentation: str, options: Mapping[str, Any]
) -> th.Tensor | dict[str, th.Tensor]:
    """One augmented copy of a batch of observations: the images, or each image key of a Dict batch with its own
    random shifts (:func:`image_keys`); vector keys unchanged."""
    if not isinstance(observations, dict):
        return augment(observations, augmentation, options)
    return {key: augment(value, augmentation, options) if key in keys else value for key, value in observations.items()}
