"""What ObjectiveSAC's policy checks: its construction arguments, and an observation given to ``predict`` before SB3
preprocesses it."""

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from sb3_dbc.common.checks import ArgumentTypeError, check_bool, check_choice, check_keys
from sb3_dbc.common.distributions import SQUASH_LOG_DETS
from sb3_dbc.common.torch_layers import CONV_INITS, SplitFeaturesExtractor

__all__ = ["check_policy_arguments", "checked_observation"]


def check_policy_arguments(
    share_features_extractor: Any,
    features_extractor_class: Any,
    log_std_bounds: Any,
    ortho_init: Any,
    conv_init: Any,
    squash_log_det: Any,
) -> None:
    """Refuse what :class:`~sb3_dbc.objective_sac.ObjectiveSACPolicy` cannot build, naming the value and what is
    accepted (``features_extractor_class`` after its default is filled in)."""
    if check_bool("share_features_extractor", share_features_extractor):
        raise ValueError(
            "share_features_extractor=True is not DBC's routing: in SB3 it lets the actor loss train the one "
            "features extractor and keeps the critic's TD loss out of it, while DBC trains the encoder with the "
            "critic's TD loss and the auxiliary objective and gives the actor its own head on the detached conv "
            "trunk. That is share_features_extractor=False, the default: leave it out"
        )
    if not (isinstance(features_extractor_class, type) and issubclass(features_extractor_class, SplitFeaturesExtractor)):
        raise TypeError(
            "ObjectiveSACPolicy needs a features extractor split into a shared trunk and a head (a "
            f"SplitFeaturesExtractor subclass such as PixelEncoder or MlpEncoder), got {features_extractor_class}"
        )
    if len(log_std_bounds) != 2 or not log_std_bounds[0] < log_std_bounds[1]:
        raise ValueError(f"log_std_bounds must be (low, high) with low < high, got {log_std_bounds}")
    check_bool("ortho_init", ortho_init)
    check_choice("conv_init", conv_init, CONV_INITS)
    if not ortho_init and conv_init != "delta_orthogonal":
        raise ValueError(
            f"conv_init={conv_init!r} chooses the kernels of ortho_init=True, but ortho_init is False (PyTorch's "
            "default initialisation): set ortho_init=True or leave conv_init out"
        )
    check_choice("squash_log_det", squash_log_det, SQUASH_LOG_DETS)


def checked_observation(observation: Any, space: spaces.Space, normalize_images: bool, name: str = "observation") -> Any:
    """An observation for SB3's ``predict``, checked against the observation space (SB3 gives raw errors for lists
    of images and accepts a float image already scaled to [0, 1], which its preprocessing divides by 255 again).

    :param observation: what was passed to ``predict``: a numpy array (a list or tuple of numbers is made into
        one), or a dict of them for a Dict space
    :param space: the policy's observation space
    :param normalize_images: whether the policy divides image observations by 255
    :param name: the observation's name in messages
    :return: the observation, lists made into arrays
    :raises ArgumentTypeError: not an array of numbers (or a dict of them for a Dict space)
    :raises ValueError: a dict with other keys than the space's, a ragged list, an image array of the wrong number
        of dimensions, or an image of a uint8 space given as floats or with values outside [0, 255]
    """
    if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
        return observation  # `env.reset()`'s (obs, info) passed whole: SB3's own message explains the two APIs
    if isinstance(space, spaces.Dict):
        if not isinstance(observation, dict):
            raise ArgumentTypeError(
                f"{name} must be a dict of numpy arrays with the keys {sorted(space.spaces)} of the Dict observation "
                f"space, got {type(observation).__name__}"
            )
        check_keys(f"keys of {name}", observation, space.spaces)
        missing = sorted(set(space.spaces) - set(observation))
        if missing:
            raise ValueError(
                f"{name} lacks the keys {missing} of the Dict observation space (its keys: {sorted(space.spaces)})"
            )
        return {
            key: checked_observation(value, space[key], normalize_images, f"{name}[{key!r}]")
            for key, value in observation.items()
        }
    if isinstance(observation, (list, tuple, int, float, np.generic)):
        try:
            observation = np.asarray(observation)
        except ValueError as error:  # a ragged list
            raise ValueError(
                f"{name} must be one array of numbers; this {type(observation).__name__} cannot be made into one ({error})"
            ) from error
    if not isinstance(observation, np.ndarray) or observation.dtype.kind not in "biuf":
        what = f"an array of {observation.dtype}" if isinstance(observation, np.ndarray) else type(observation).__name__
        raise ArgumentTypeError(f"{name} must be a numpy array of numbers as the env returns it, got {what}")
    if is_image_space(space) and observation.ndim not in (len(space.shape), len(space.shape) + 1):
        # SB3's image transpose fails on these with a bare "axes don't match array"; other shapes get its message.
        raise ValueError(
            f"{name} must be one image of shape {space.shape} or a batch (n_envs, {', '.join(map(str, space.shape))}), "
            f"got an array of shape {observation.shape}"
        )
    if normalize_images and is_image_space(space) and observation.dtype != space.dtype:
        # The policy scales uint8 images to [0, 1] itself: a scaled or float image would silently be scaled again.
        in_range = observation.size == 0 or (observation.min() >= 0 and observation.max() <= 255)
        if observation.dtype.kind not in "iu" or not in_range:
            values = f" values in [{observation.min()}, {observation.max()}]" if observation.size else ""
            raise ValueError(
                f"{name} must be an image of integers in [0, 255] like the observation space ({space.dtype}), got "
                f"{observation.dtype}{values}: pass the env's observation as it is (the policy divides it by 255)"
            )
    return observation
