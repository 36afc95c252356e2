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
2. :class:`~sb3_dbc.envs.highway_reward.DrivingReward`: the paper's reward computed each tick from highway-env's state;
3. :class:`~sb3_dbc.envs.wrappers.ActionRepeat`: ``action_repeat`` ticks per agent step, rewards summed;
4. :class:`~sb3_dbc.envs.highway_pixels.HighwayPixelObservation`: one top-down render per agent step
   (:class:`~sb3_dbc.envs.highway_pixels.HighwayCamera`), random vehicle colours each episode, and a
   distractor background outside the road (any kind of :mod:`sb3_dbc.envs.distractor_registry`, as for
   the dm-control envs);
5. :class:`~sb3_dbc.envs.wrappers.ChannelFrameStack`: ``(3 * frame_stack, H, W)`` uint8, oldest first.

Reward and episode (see :class:`~sb3_dbc.envs.highway_reward.DrivingReward`): per tick ``progress - impulse_coef * impulse -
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

The camera and the pixel wrapper live in :mod:`sb3_dbc.envs.highway_pixels` (with the pitfalls of
highway-env's own rendering that they avoid), the reward in :mod:`sb3_dbc.envs.highway_reward`; this module
builds the chain.

highway-env is an optional dependency (``pip install "sb3-dbc[driving]"``); it is imported only when an
env is made, so ``import sb3_dbc`` and the registered id ``"sb3_dbc/highway-v0"`` work without it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from sb3_dbc.common.checks import check_bool, check_int, check_keys, check_number
from sb3_dbc.envs.arguments import (
    ACTION_REPEAT_RANGE,
    FRAME_STACK_RANGE,
    check_image_size,
    check_render_mode,
    check_seed,
)
from sb3_dbc.envs.distractor_registry import distractor_spec
from sb3_dbc.envs.highway_pixels import INSTALL_HINT, HighwayCamera, HighwayPixelObservation, import_highway_env
from sb3_dbc.envs.highway_reward import VEHICLE_MASS, DrivingReward
from sb3_dbc.envs.registration import HIGHWAY_ENV_ID, register_highway_envs
from sb3_dbc.envs.wrappers import ActionRepeat, ChannelFrameStack

__all__ = [
    "HIGHWAY_ENV_ID",
    "INSTALL_HINT",
    "RESERVED_CONFIG_KEYS",
    "VEHICLE_MASS",
    "DrivingReward",
    "HighwayCamera",
    "HighwayPixelObservation",
    "import_highway_env",
    "make_highway_env",
    "register_highway_envs",
]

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
            raise ValueError(f"highway_config must not set {key!r}: {RESERVED_CONFIG_KEYS[key]} (got {extra[key]!r})")
    check_keys("highway_config keys", extra, set(HighwayEnvFast.default_config()) - set(RESERVED_CONFIG_KEYS))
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
    **distractor_options: Any,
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
    :param distractor: background outside the road, a kind of
        :data:`~sb3_dbc.envs.distractor_registry.DISTRACTOR_KINDS` ("none": highway-env's grey), as in
        :func:`sb3_dbc.make_dmc_env`.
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
    :param distractor_options: the other fields of :class:`~sb3_dbc.envs.distractor_registry.DistractorSpec`
        (``video_dir`` / ``video_files``, e.g. Kinetics "driving_car", ``grayscale_background``,
        ``distractor_kwargs``, ...), as for :func:`sb3_dbc.make_dmc_env`.
    :return: the wrapped environment.
    :raises ImportError: highway-env is not installed.
    :raises ValueError: an unknown name or an out-of-range value (the message lists what is accepted).
    """
    height, width = check_image_size(image_size)
    frame_stack = check_int("frame_stack", frame_stack, *FRAME_STACK_RANGE)
    action_repeat = check_int("action_repeat", action_repeat, *ACTION_REPEAT_RANGE)
    seed = check_seed(seed)
    spec = distractor_spec(make_highway_env, distractor, distractor_options)
    check_render_mode(render_mode)
    random_vehicle_colors = check_bool("random_vehicle_colors", random_vehicle_colors)
    random_ego_color = check_bool("random_ego_color", random_ego_color)
    offroad_terminal = check_bool("offroad_terminal", offroad_terminal)
    view_length = check_number("view_length", view_length, 0.0, 1000.0, low_open=True)
    ego_position = check_number("ego_position", ego_position, 0.0, 1.0)
    simulation_frequency = check_int("simulation_frequency", simulation_frequency, 1, 100)
    lanes_count = check_int("lanes_count", lanes_count, 1, 10)
    vehicles_count = check_int("vehicles_count", vehicles_count, 0, 200)
    duration = check_number("duration", duration, 0.0, 3600.0, low_open=True)

    import_highway_env()
    config = _highway_config(simulation_frequency, lanes_count, vehicles_count, duration, offroad_terminal, highway_config)
    # Build the background before the simulator: bad video files fail first.
    background = spec.build(height, width)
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
        random_vehicle_colors=random_vehicle_colors,
        random_ego_color=random_ego_color,
    )
    return ChannelFrameStack(env, frame_stack)
