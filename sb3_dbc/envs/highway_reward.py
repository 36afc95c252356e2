"""The paper's CARLA driving reward and metrics, computed from highway-env's state each simulator tick.

See :class:`DrivingReward`, and :mod:`sb3_dbc.envs.highway` for where it sits in the wrapper chain.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_dbc.common.checks import check_number

__all__ = ["VEHICLE_MASS", "DrivingReward"]

#: Mass of every car for the collision impulse proxy, kg (highway-env has no masses; a mid-size car).
VEHICLE_MASS = 1500.0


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
    highway-env's own reward and its ``info["rewards"]`` terms are replaced. See :mod:`sb3_dbc.envs.highway` for
    the ``info`` keys.

    :param env: a highway-env environment with ``ContinuousAction`` ``[throttle, steering]``.
    :param impulse_coef: weight of the impulse (1e-4 in the paper).
    :param steer_coef: weight of ``|steer|`` (1 in the paper).
    :param vehicle_mass: mass of every car, kg, for the impulse proxy.
    """

    def __init__(self, env: gym.Env, impulse_coef: float = 1e-4, steer_coef: float = 1.0, vehicle_mass: float = VEHICLE_MASS):
        super().__init__(env)
        self.impulse_coef = check_number("impulse_coef", impulse_coef, 0)
        self.steer_coef = check_number("steer_coef", steer_coef, 0)
        self.vehicle_mass = check_number("vehicle_mass", vehicle_mass, 0, low_open=True, why=" (kg)")
        space = env.action_space
        if not isinstance(space, spaces.Box) or space.shape != (2,):
            raise ValueError(f"DrivingReward needs the 2-d [throttle, steering] Box action space, got {space}.")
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
