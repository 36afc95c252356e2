"""Tests of make_highway_env: the highway driving task from pixels (small images, few steps)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env as gym_check_env  # noqa: E402
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402

import sb3_dbc  # noqa: E402
from sb3_dbc.envs.distractor_registry import DISTRACTORS, background_kinds  # noqa: E402
from sb3_dbc.envs.highway import HIGHWAY_ENV_ID, VEHICLE_MASS, make_highway_env  # noqa: E402

HAS_HIGHWAY = importlib.util.find_spec("highway_env") is not None
needs_highway = pytest.mark.skipif(not HAS_HIGHWAY, reason='highway-env is not installed (pip install "sb3-dbc[driving]")')

SIZE = (40, 80)  # >= 36 so that SB3's image checks do not warn; wide, like the default (64, 128)
VIEW = 32.0  # metres across the width: 2.5 px/m, so that a 2 m wide car keeps coloured pixels inside its outline
GREY = (100, 100, 100)  # highway-env's WorldSurface.GREY, the fill colour of the whole surface
EGO_YELLOW = (200, 200, 0)  # highway-env's VehicleGraphics.DEFAULT_COLOR, the colour of a plain Vehicle


def small_env(**kwargs) -> gym.Env:
    options = {"image_size": SIZE, "view_length": VIEW, "vehicles_count": 6, "seed": 0, **kwargs}
    return make_highway_env(**options)


def pixel_wrapper(env: gym.Env):
    return env.env  # ChannelFrameStack -> HighwayPixelObservation


def newest(obs: np.ndarray) -> np.ndarray:
    """The newest frame of a stacked observation as (H, W, 3)."""
    return obs[-3:].transpose(1, 2, 0)


def colour_mask(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(frame == np.array(colour, dtype=np.uint8), axis=-1)


# ---------------------------------------------------------------- optional dependency


def test_import_and_registration_without_highway_env():
    """``import sb3_dbc`` works without highway-env, the id is registered, and making the env says how to install it."""
    script = textwrap.dedent(
        """
        import importlib.abc, sys

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("highway_env", "pygame"):
                    raise ImportError(f"No module named {name!r} (blocked by the test)")
                return None

        sys.meta_path.insert(0, Block())
        import gymnasium as gym
        import sb3_dbc
        assert "sb3_dbc/highway-v0" in gym.registry
        assert "highway_env" not in sys.modules and "pygame" not in sys.modules
        try:
            sb3_dbc.make_highway_env()
        except ImportError as error:
            assert 'pip install "sb3-dbc[driving]"' in str(error), error
            print("OK")
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("OK")


# ---------------------------------------------------------------- spaces, API checkers, registration


@needs_highway
def test_spaces_dtype_and_frame_stack():
    env = small_env(frame_stack=3)
    obs, info = env.reset()
    assert env.observation_space == gym.spaces.Box(0, 255, (9, *SIZE), np.uint8)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert obs.shape == (9, *SIZE) and obs.dtype == np.uint8
    assert env.get_wrapper_attr("num_stack") == 3 and env.get_wrapper_attr("frame_channels") == 3
    previous = newest(obs).copy()
    obs, *_ = env.step(np.array([0.5, 0.0], dtype=np.float32))
    # Oldest first, newest last: the previous newest frame moved one slot back.
    np.testing.assert_array_equal(obs[3:6].transpose(1, 2, 0), previous)
    assert info["state"].shape == (5 * (1 + 6),)
    env.close()


@needs_highway
@pytest.mark.parametrize("distractor", DISTRACTORS)
def test_check_env_each_distractor(distractor):
    env = gym.make(HIGHWAY_ENV_ID, image_size=SIZE, vehicles_count=4, distractor=distractor)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env)  # also re-makes the env from its spec with render_mode="rgb_array"
        sb3_check_env(env, warn=True)
    complaints = [str(w.message) for w in caught if "different from the unwrapped version" not in str(w.message)]
    assert complaints == []
    env.close()


@needs_highway
def test_registered_id_forwards_kwargs_and_renders():
    env = gym.make(HIGHWAY_ENV_ID, image_size=(32, 48), frame_stack=2, vehicles_count=3, render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    assert obs.shape == (6, 32, 48)
    np.testing.assert_array_equal(env.render(), newest(obs))
    env.close()


@needs_highway
def test_dbc_encoder_takes_the_observation():
    import torch as th

    env = small_env()
    obs, _ = env.reset()
    encoder = sb3_dbc.PixelEncoder(env.observation_space, features_dim=8)
    features = encoder(th.as_tensor(obs[None]).float() / 255.0)
    assert features.shape == (1, 8)
    env.close()


# ---------------------------------------------------------------- the three rendering traps


@needs_highway
def test_dummy_sdl_driver_does_not_give_black_frames(monkeypatch):
    """highway-env's own viewer draws nothing under SDL_VIDEODRIVER=dummy; our camera never uses the display."""
    import pygame

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = small_env()
    obs, _ = env.reset()
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    frame = newest(obs)
    assert frame.any()
    assert colour_mask(frame, GREY).mean() > 0.3  # the tarmac and verge
    assert colour_mask(frame, (255, 255, 255)).any()  # lane markings
    assert not pygame.display.get_init()
    env.close()


@needs_highway
def test_all_black_frame_raises(monkeypatch):
    from highway_env.road.graphics import RoadGraphics

    env = small_env()
    monkeypatch.setattr(RoadGraphics, "display", staticmethod(lambda road, surface: surface.fill((0, 0, 0))))
    monkeypatch.setattr(RoadGraphics, "display_traffic", staticmethod(lambda *args, **kwargs: None))
    with pytest.raises(RuntimeError, match="all-black frame"):
        env.reset()
    env.close()


@needs_highway
def test_orientation_road_horizontal_ego_faces_right_and_vehicles_where_the_map_says():
    env = small_env(ego_position=0.3, random_vehicle_colors=True, vehicles_count=10)
    obs, _ = env.reset(seed=5)
    frame = newest(obs)
    height, width = SIZE
    # Lane markings are horizontal lines: some row is mostly white, no column is.
    white = colour_mask(frame, (255, 255, 255))
    assert white.mean(axis=1).max() > 0.9 and white.mean(axis=0).max() < 0.5
    # The ego (yellow body) sits at ego_position of the width, mid-height (pygame truncates to whole pixels) ...
    ys, xs = np.nonzero(colour_mask(frame, EGO_YELLOW))
    assert abs(xs.mean() - 0.3 * width) <= 3 and abs(ys.mean() - height / 2) <= 2
    assert xs.max() - xs.min() > 2 * (ys.max() - ys.min())  # long along the road, narrow across it
    # (a left-right flip would put it at 0.7 of the width, a transpose would make it tall and narrow).
    # Two other vehicles placed at known offsets show their own colours where the geometry says: x along
    # the width (ahead = right), y down the height; an upside-down or mirrored frame fails this.
    hw = env.unwrapped
    ego = hw.vehicle
    scaling = width / VIEW
    lane = ego.lane_index[2]
    side = 1 if lane + 1 < 3 else -1  # a neighbouring lane (3 lanes, 4 m apart)
    for vehicle, (dx, dy) in zip(hw.road.vehicles[1:3], [(10.0, 4.0 * side), (-6.0, 4.0 * side)], strict=True):
        vehicle.position = ego.position + np.array([dx, dy])
        vehicle.heading = ego.heading
    frame = pixel_wrapper(env).camera.render_rgb()
    for vehicle, (dx, dy) in zip(hw.road.vehicles[1:3], [(10.0, 4.0 * side), (-6.0, 4.0 * side)], strict=True):
        col, row = int(round(0.3 * width + dx * scaling)), int(round(0.5 * height + dy * scaling))
        patch = frame[row - 1 : row + 2, col - 2 : col + 3]
        assert colour_mask(patch, vehicle.color).any(), (vehicle.color, col, row)
        assert not colour_mask(frame[height - 1 - row], vehicle.color).any()  # not mirrored vertically
    env.close()


@needs_highway
def test_first_observation_after_reset_is_not_blank():
    env = small_env(frame_stack=4, action_repeat=1, duration=0.3)  # 3 ticks of 0.1 s per episode
    for _episode in range(2):
        obs, _ = env.reset()
        frames = obs.reshape(4, 3, *SIZE)
        for frame in frames:
            assert frame.any() and (frame == np.array(GREY, dtype=np.uint8)[:, None, None]).all(axis=0).mean() > 0.3
            np.testing.assert_array_equal(frame, frames[-1])  # the reset frame fills the whole stack
        truncated = False
        while not truncated:
            obs, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
            assert not terminated
    env.close()


# ---------------------------------------------------------------- distractor background


@needs_highway
@pytest.mark.parametrize("distractor", background_kinds())
def test_background_replaces_only_off_road_pixels(distractor):
    plain = small_env(seed=7, lanes_count=2)  # 8 m of road in a 16 m high view: a wide verge
    distracted = small_env(seed=7, lanes_count=2, distractor=distractor, grayscale_background=False)
    obs_plain, _ = plain.reset()
    obs_distracted, _ = distracted.reset()
    for step in range(4):
        frame_plain, frame_distracted = newest(obs_plain), newest(obs_distracted)
        changed = np.any(frame_plain != frame_distracted, axis=-1)
        mask = pixel_wrapper(distracted).camera.background_mask(frame_plain)
        assert changed.any() and not (changed & ~mask).any()  # only masked pixels change
        assert colour_mask(frame_plain, GREY)[mask].all()  # and they were the untouched fill colour
        # Independently of the mask: rows whose world y lies on the road (lanes at y = 0 and 4 m, 4 m wide) never change.
        surface = pixel_wrapper(plain).camera.surface
        world_y = surface.origin[1] + (np.arange(SIZE[0]) + 0.5) / surface.scaling
        road_rows = (world_y > -2.0 + 0.5) & (world_y < 6.0 - 0.5)
        verge_rows = (world_y < -2.0 - 0.5) | (world_y > 6.0 + 0.5)
        assert road_rows.any() and not changed[road_rows].any()
        assert verge_rows.any() and mask[verge_rows].all()  # the verge (no vehicle goes there) is replaced
        action = np.array([0.2, 0.05 * (-1) ** step], dtype=np.float32)
        obs_plain, *_ = plain.step(action)
        obs_distracted, *_ = distracted.step(action)
    plain.close()
    distracted.close()


@needs_highway
def test_random_vehicle_colours_change_per_episode_and_follow_the_seed():
    env = small_env(seed=11)
    env.reset()
    hw = env.unwrapped
    first = [vehicle.color for vehicle in hw.road.vehicles[1:]]
    assert not hasattr(hw.vehicle, "color")  # the ego keeps highway-env's colour by default
    assert len(set(first)) == len(first) and GREY not in first
    env.reset()
    second = [vehicle.color for vehicle in hw.road.vehicles[1:]]
    assert second != first
    env.reset(seed=11)
    assert [vehicle.color for vehicle in hw.road.vehicles[1:]] == first
    env.close()

    env = small_env(seed=11, random_ego_color=True, random_vehicle_colors=False)
    env.reset()
    hw = env.unwrapped
    assert hasattr(hw.vehicle, "color") and not any(hasattr(v, "color") for v in hw.road.vehicles[1:])
    env.close()


@needs_highway
def test_vehicle_colours_never_take_the_road_fill_colour():
    class Rigged:
        def __init__(self):
            self.draws = [np.array(GREY), np.array([1, 2, 3])]

        def integers(self, low, high, size):
            return self.draws.pop(0)

    env = small_env()
    wrapper = pixel_wrapper(env)
    wrapper._rng = Rigged()
    assert wrapper._random_colour() == (1, 2, 3)  # the grey draw was rejected
    env.close()


@needs_highway
def test_same_seed_same_observations():
    def rollout(seed: int) -> list[np.ndarray]:
        env = small_env(seed=seed, distractor="ideal_gas")
        obs, _ = env.reset()
        observations = [obs]
        for step in range(3):
            obs, *_ = env.step(np.array([0.3, 0.1 * step], dtype=np.float32))
            observations.append(obs)
        env.close()
        return observations

    first, again, other = rollout(2), rollout(2), rollout(3)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, b) for a, b in zip(first, other, strict=True))


# ---------------------------------------------------------------- reward, metrics, episode end


@needs_highway
def test_reward_is_progress_minus_steer_penalty_and_metrics():
    env = small_env(vehicles_count=0, action_repeat=2, steer_coef=0.5)
    _, info = env.reset()
    x0 = info["state"][0]
    assert info["distance"] == 0.0 and info["crash_intensity"] == 0.0 and not info["crashed"]
    for action in ([0.4, 0.3], [-0.5, -0.2], [0.0, 0.0]):
        x_before = info["state"][0]
        _, reward, terminated, truncated, info = env.step(np.array(action, dtype=np.float32))
        progress = info["state"][0] - x_before  # the lanes run along +x: progress is the x displacement
        assert progress > 0
        # float32 actions: |steer| is within 1e-7 of the python float
        assert reward == pytest.approx(progress - 0.5 * 2 * abs(action[1]), abs=1e-6)
        assert info["steer"] == pytest.approx(abs(action[1])) and info["brake"] == pytest.approx(max(0.0, -action[0]))
        assert not terminated and not truncated
    assert info["distance"] == pytest.approx(info["state"][0] - x0)
    env.close()


@needs_highway
def test_distance_sums_progress_and_time_limit_truncates():
    env = small_env(vehicles_count=0, action_repeat=2, simulation_frequency=10, duration=1.0)
    _, info = env.reset()
    x0, total, steps, truncated = info["state"][0], 0.0, 0, False
    while not truncated:
        _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        total += reward
        steps += 1
        assert not terminated
    assert steps == 5  # 1 s at 0.2 s per agent step (highway-env's float time sum alone would give 6)
    assert info["distance"] == pytest.approx(info["state"][0] - x0) == pytest.approx(total)
    env.close()


@needs_highway
def test_crash_into_a_vehicle_terminates_with_the_impulse_proxy():
    env = small_env(vehicles_count=1, action_repeat=1)
    env.reset()
    hw = env.unwrapped
    ego, other = hw.road.vehicles[0], hw.road.vehicles[1]
    other.position = ego.position + np.array([ego.LENGTH + 0.5, 0.0])
    # 10 m/s against the ego's 25: the 0.5 m gap closes within the first 0.1 s tick.
    other.heading, other.speed, other.lane_index, other.lane = ego.heading, 10.0, ego.lane_index, ego.lane
    ego_velocity, other_velocity = ego.velocity.copy(), other.velocity.copy()
    _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
    expected = VEHICLE_MASS / 2 * np.linalg.norm(ego_velocity - other_velocity)  # reduced mass of two equal cars
    assert terminated and not truncated
    assert info["crashed"] and info["collision"] == "vehicle"
    assert info["crash_intensity"] == pytest.approx(expected)
    assert reward == pytest.approx(info["distance"] - 1e-4 * expected)
    env.close()


@needs_highway
def test_leaving_the_road_is_a_barrier_crash():
    env = small_env(vehicles_count=0, action_repeat=1, lanes_count=2)
    env.reset()
    ego = env.unwrapped.vehicle
    lane = ego.lane
    # Put the ego at the outer edge of its lane, heading off the road at 30 degrees.
    outward = -1.0 if ego.lane_index[2] == 0 else 1.0
    ego.position = lane.position(lane.local_coordinates(ego.position)[0], outward * 0.45 * lane.width)
    ego.heading = outward * np.deg2rad(30.0)
    velocity = ego.velocity.copy()
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["collision"] == "barrier" and info["crashed"]
    assert info["crash_intensity"] == pytest.approx(VEHICLE_MASS * abs(velocity[1]))
    assert reward == pytest.approx(info["distance"] - 1e-4 * info["crash_intensity"])
    env.close()

    env = small_env(vehicles_count=0, action_repeat=1, lanes_count=2, offroad_terminal=False)
    env.reset()
    ego = env.unwrapped.vehicle
    outward = -1.0 if ego.lane_index[2] == 0 else 1.0
    ego.position = ego.lane.position(ego.lane.local_coordinates(ego.position)[0], outward * 0.45 * ego.lane.width)
    ego.heading = outward * np.deg2rad(30.0)
    _, _, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert not terminated and not info["crashed"] and info["crash_intensity"] == 0.0
    env.close()


# ---------------------------------------------------------------- bad input


@needs_highway
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"distractor": "clouds"}, ValueError, "Unknown distractor 'clouds'; accepted: none, ideal_gas, video"),
        ({"image_size": 8}, ValueError, r"image_size must be an integer in \[16, 512\], got 8"),
        ({"image_size": (32, 64, 3)}, TypeError, "image_size must be an int or a \\(height, width\\) pair"),
        ({"frame_stack": 0}, ValueError, r"frame_stack must be an integer in \[1, 16\], got 0"),
        ({"action_repeat": 1.5}, TypeError, "action_repeat must be an int"),
        ({"seed": -1}, ValueError, r"seed must be an integer in \[0, 4294967295\], got -1"),
        ({"view_length": 0.0}, ValueError, r"view_length must be a number in \(0.0, 1000.0\], got 0.0"),
        ({"ego_position": 1.5}, ValueError, r"ego_position must be a number in \[0.0, 1.0\], got 1.5"),
        ({"duration": "long"}, TypeError, "duration must be a number"),
        ({"lanes_count": 0}, ValueError, r"lanes_count must be an integer in \[1, 10\], got 0"),
        ({"random_vehicle_colors": "yes"}, TypeError, "random_vehicle_colors must be True or False"),
        ({"render_mode": "human"}, ValueError, "Unknown render_mode 'human'"),
        ({"impulse_coef": -1.0}, ValueError, "impulse_coef must be a number >= 0"),
        ({"vehicle_mass": 0}, ValueError, "vehicle_mass must be a number > 0"),
        ({"highway_config": {"lanes_count": 4}}, ValueError, "highway_config must not set 'lanes_count': use lanes_count="),
        ({"highway_config": {"observation": {}}}, ValueError, "must not set 'observation'"),
        ({"highway_config": {"vehicle_density": 2}}, ValueError, r"Unknown highway_config keys \['vehicle_density'\]"),
        ({"video_dir": "/nonexistent"}, ValueError, "only used with distractor='video'"),
        (
            {"distractor": "ideal_gas", "distractor_kwargs": {"speed": 2}},
            ValueError,
            r"Unknown distractor_kwargs for distractor='ideal_gas' \['speed'\]; accepted: dt, n_discs",
        ),
        ({"distractor": "video", "video_dir": "/nonexistent/videos"}, ValueError, "neither a folder, a file nor a glob"),
    ],
)
def test_bad_input_raises_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        make_highway_env(**kwargs)
