"""highway-env's scenarios behind drivesim's interface.

Every highway-env scenario here is configured with continuous steering *and* throttle
(``ContinuousAction`` with ``longitudinal`` and ``lateral`` both on) and a ray-like
``LidarObservation``, and wrapped by :class:`RayDrivingWrapper` so that it looks like a
drivesim env to an agent:

- action: ``Box([-1, 1]^2)`` float32, ``[steering, throttle]`` (drivesim's order;
  highway-env's own order is ``[throttle, steering]``, the wrapper swaps them);
- observation: a 1-D ``Box`` float32: the lidar's ``cells`` normalised distances, then its
  ``cells`` normalised relative speeds (rolled into the car's frame: cell 0 looks ahead,
  then counter-clockwise), then four ego features (speed / 40 m/s, sine of the
  heading relative to the lane, lateral offset / lane width, on-road flag). highway-env's
  lidar sees vehicles only, not road edges; the ego features let a policy keep its lane;
- info: highway-env's keys plus drivesim-style ``collisions`` (cumulative count of crashes
  and of departures from the road, where drivesim's walls would have been), ``speed``
  (m/s), ``progress`` (m driven along the lane direction, cumulative), ``time`` (s) and
  ``track`` (the scenario name), so that the regression runner measures them alike.

Each is registered with Gymnasium as ``scenario/NAME-v0`` (``import scenarios`` does it),
so ``gymnasium.make("scenarios:scenario/highway-v0")`` works in a fresh process.
Rendering stays headless: ``SDL_VIDEODRIVER`` defaults to ``dummy`` and highway-env renders
off screen unless ``render_mode="human"``; stepping never renders.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import gymnasium as gym
import numpy as np

LIDAR_CELLS = 16
LIDAR_RANGE = 60.0  # m
SPEED_SCALE = 40.0  # m/s
EGO_FEATURES = ("speed", "heading_error_sin", "lateral_offset", "on_road")


def _continuous(**extra: Any) -> dict:
    return {"type": "ContinuousAction", "longitudinal": True, "lateral": True, **extra}


def _lidar(cells: int = LIDAR_CELLS, maximum_range: float = LIDAR_RANGE) -> dict:
    return {"type": "LidarObservation", "cells": cells, "maximum_range": maximum_range, "normalize": True}


@dataclass(frozen=True)
class HighwayScenario:
    name: str
    description: str
    entry_point: str  # "module:Class" of the highway-env env
    config: dict = field(default_factory=dict)


HIGHWAY_SCENARIOS: dict[str, HighwayScenario] = {
    s.name: s
    for s in [
        HighwayScenario(
            "highway",
            "highway-env highway: 3-lane motorway in IDM traffic, keep the lane and speed without crashing",
            "highway_env.envs.highway_env:HighwayEnv",
            {"lanes_count": 3, "vehicles_count": 15, "duration": 40, "simulation_frequency": 10,
             "policy_frequency": 5, "ego_spacing": 1.5},
        ),
        HighwayScenario(
            "merge",
            "highway-env merge: a slip road joins the motorway ahead, get through without crashing",
            "scenarios.highway:ContinuousMergeEnv",
            {"simulation_frequency": 10, "policy_frequency": 5},
        ),
        HighwayScenario(
            "roundabout",
            "highway-env roundabout: enter a two-lane roundabout in traffic and leave by the exit",
            "scenarios.highway:ContinuousRoundaboutEnv",
            {"simulation_frequency": 10, "policy_frequency": 5},
        ),
        HighwayScenario(
            "intersection",
            "highway-env intersection: cross an unsignalised four-way junction with traffic spawning",
            "highway_env.envs.intersection_env:IntersectionEnv",
            {"simulation_frequency": 10, "policy_frequency": 5, "initial_vehicle_count": 6},
        ),
        HighwayScenario(
            "racetrack",
            "highway-env racetrack: follow a winding two-lane circuit with one other car, stay on the road",
            "highway_env.envs.racetrack_env:RacetrackEnv",
            {"simulation_frequency": 15, "policy_frequency": 5, "duration": 60},
        ),
    ]
}


#: the keyword arguments of ``scenario/NAME-v0`` besides ``render_mode``
HIGHWAY_KWARGS = ("config", "lidar_cells", "lidar_range")


class HighwaySettingError(ValueError):
    """A bad keyword argument of a highway-env scenario; ``key`` names it (``config.NAME`` for a
    key of highway-env's config), ``problem`` says what is wrong."""

    def __init__(self, scenario: str, key: str, problem: str):
        self.scenario = scenario
        self.key = key
        self.problem = problem
        super().__init__(f"scenario/{scenario}-v0: {key}: {problem}")


def config_keys(scenario: str) -> list[str]:
    """The keys of highway-env's config for ``scenario`` (its env class's ``default_config()``)."""
    from gymnasium.envs.registration import load_env_creator

    return sorted(load_env_creator(HIGHWAY_SCENARIOS[scenario].entry_point).default_config())


def check_highway_settings(scenario: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """Validate the keyword arguments of ``scenario/NAME-v0`` (``config``, ``lidar_cells``,
    ``lidar_range``): every key of ``config`` must be one of highway-env's for that env.
    Returns them with ``lidar_range`` as a float; raises :class:`HighwaySettingError`."""
    if scenario not in HIGHWAY_SCENARIOS:
        raise HighwaySettingError(scenario, "id", "unknown highway-env scenario; known: "
                                  + ", ".join(gym_id(n) for n in HIGHWAY_SCENARIOS))
    out = dict(kwargs)
    for key, value in kwargs.items():
        if key not in HIGHWAY_KWARGS:
            raise HighwaySettingError(scenario, key, f"unknown keyword argument (known: {', '.join(HIGHWAY_KWARGS)})")
    config = kwargs.get("config")
    if config is not None:
        if not isinstance(config, dict):
            raise HighwaySettingError(scenario, "config", f"expected a table (highway-env's config), got {config!r}")
        known = config_keys(scenario)
        for key in config:
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise HighwaySettingError(scenario, f"config.{key}", f"not a key of highway-env's config{hint}; "
                                          f"known: {', '.join(known)}")
    cells = kwargs.get("lidar_cells", LIDAR_CELLS)
    if not isinstance(cells, int) or isinstance(cells, bool) or cells < 1:
        raise HighwaySettingError(scenario, "lidar_cells", f"expected a positive integer, got {cells!r}")
    rng = kwargs.get("lidar_range", LIDAR_RANGE)
    if not isinstance(rng, (int, float)) or isinstance(rng, bool) or not math.isfinite(rng) or rng <= 0:
        raise HighwaySettingError(scenario, "lidar_range", f"expected a positive number, got {rng!r}")
    if "lidar_range" in kwargs:
        out["lidar_range"] = float(rng)
    return out


def gym_id(name: str) -> str:
    return f"scenario/{name}-v0"


# -- highway-env envs whose rewards assume a discrete action ---------------------------
# MergeEnv and RoundaboutEnv compute ``action in [0, 2]`` (a lane change of the discrete
# meta-action), which raises for an array. Under continuous control no discrete lane change
# exists, so they are evaluated with ``None``.

def _continuous_subclasses():
    from highway_env.envs.merge_env import MergeEnv
    from highway_env.envs.roundabout_env import RoundaboutEnv

    class _ContinuousMergeEnv(MergeEnv):
        def _rewards(self, action):  # noqa: D401
            return super()._rewards(None)

    class _ContinuousRoundaboutEnv(RoundaboutEnv):
        def _rewards(self, action):
            return super()._rewards(None)

    return _ContinuousMergeEnv, _ContinuousRoundaboutEnv


def __getattr__(name: str):  # lazy, so that importing this module does not import highway_env
    if name in ("ContinuousMergeEnv", "ContinuousRoundaboutEnv"):
        merge, roundabout = _continuous_subclasses()
        globals()["ContinuousMergeEnv"] = merge
        globals()["ContinuousRoundaboutEnv"] = roundabout
        merge.__name__ = merge.__qualname__ = "ContinuousMergeEnv"
        roundabout.__name__ = roundabout.__qualname__ = "ContinuousRoundaboutEnv"
        return globals()[name]
    raise AttributeError(name)


# IntersectionEnv sets IDMVehicle's class attributes at every reset (a lower jam distance,
# other comfort accelerations), which would change every later highway-env scenario run in
# the same process: a trajectory would then depend on which runs its worker did before.
# Every reset starts from IDMVehicle's own values instead.
_IDM_ATTRS = ("DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN")
_IDM_DEFAULTS: dict[str, float] = {}


def _restore_idm_defaults() -> None:
    from highway_env.vehicle.behavior import IDMVehicle

    if not _IDM_DEFAULTS:
        from highway_env.vehicle.controller import ControlledVehicle

        # IDMVehicle's values in highway-env's source (behavior.py)
        _IDM_DEFAULTS.update(DISTANCE_WANTED=5.0 + ControlledVehicle.LENGTH, COMFORT_ACC_MAX=3.0, COMFORT_ACC_MIN=-5.0)
    for k, v in _IDM_DEFAULTS.items():
        setattr(IDMVehicle, k, v)


class RayDrivingWrapper(gym.Wrapper):
    """drivesim's interface on a highway-env env (see the module docstring)."""

    def __init__(self, env: gym.Env, name: str = ""):
        super().__init__(env)
        self.name = name
        base = env.unwrapped
        lidar = base.observation_type
        self.cells = int(lidar.cells)
        n = 2 * self.cells + len(EGO_FEATURES)
        low = np.full(n, -1.0, dtype=np.float32)
        low[-1] = 0.0
        self.observation_space = gym.spaces.Box(low=low, high=np.ones(n, dtype=np.float32), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._collisions = 0
        self._crashed = False
        self._progress = 0.0
        self._time = 0.0

    # the controlled vehicle and its lane geometry
    def _ego(self) -> np.ndarray:
        v = self.env.unwrapped.vehicle
        speed = float(v.speed)
        heading_err = 0.0
        lateral = 0.0
        lane = getattr(v, "lane", None)
        if lane is not None:
            try:
                lon, lat = lane.local_coordinates(v.position)
                heading_err = float(np.sin(v.heading - lane.heading_at(lon)))
                lateral = float(np.clip(lat / max(lane.width_at(lon), 1e-6), -1.0, 1.0))
            except Exception:  # some lanes cannot project every point
                pass
        return np.array(
            [np.clip(speed / SPEED_SCALE, -1.0, 1.0), heading_err, lateral, float(v.on_road)], dtype=np.float32
        )

    def _forward_speed(self) -> float:
        v = self.env.unwrapped.vehicle
        lane = getattr(v, "lane", None)
        try:
            lon, _ = lane.local_coordinates(v.position)
            return float(v.speed * np.cos(v.heading - lane.heading_at(lon)))
        except Exception:
            return float(v.speed)

    def _obs(self, lidar: np.ndarray) -> np.ndarray:
        lidar = np.asarray(lidar, dtype=np.float32).reshape(self.cells, 2)
        # highway-env's lidar is in the world frame; roll it so that cell 0 looks ahead
        lidar_type = self.env.unwrapped.observation_type
        shift = lidar_type.angle_to_index(float(self.env.unwrapped.vehicle.heading) + lidar_type.angle / 2)
        lidar = np.roll(lidar, -shift, axis=0)
        flat = np.concatenate([lidar[:, 0], lidar[:, 1], self._ego()])
        return np.clip(flat, self.observation_space.low, self.observation_space.high).astype(np.float32)

    def _info(self, info: dict) -> dict:
        info = dict(info)
        info.update(
            collisions=self._collisions,
            speed=float(self.env.unwrapped.vehicle.speed),
            progress=self._progress,
            time=self._time,
            track=self.name,
        )
        return info

    def reset(self, **kwargs):
        _restore_idm_defaults()
        obs, info = self.env.reset(**kwargs)
        self._collisions = 0
        v = self.env.unwrapped.vehicle
        self._crashed = bool(v.crashed) or not bool(v.on_road)
        self._progress = 0.0
        self._time = 0.0
        return self._obs(obs), self._info(info)

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(2)
        # drivesim order [steering, throttle] -> highway-env order [throttle, steering]
        obs, reward, terminated, truncated, info = self.env.step(np.array([a[1], a[0]], dtype=np.float32))
        base = self.env.unwrapped
        dt = 1.0 / base.config["policy_frequency"]
        self._time += dt
        self._progress += self._forward_speed() * dt
        # a crash, or leaving the road (drivesim's walls would have stopped the car there)
        crashed = bool(base.vehicle.crashed) or not bool(base.vehicle.on_road)
        if crashed and not self._crashed:
            self._collisions += 1
        self._crashed = crashed
        return self._obs(obs), float(reward), bool(terminated), bool(truncated), self._info(info)


def make_highway_env(scenario: str, config: dict | None = None, render_mode: str | None = None,
                     lidar_cells: int = LIDAR_CELLS, lidar_range: float = LIDAR_RANGE) -> gym.Env:
    """Gymnasium entry point of ``scenario/NAME-v0``; ``config`` updates highway-env's config."""
    import highway_env  # noqa: F401  (registers highway-env's own ids)
    from gymnasium.envs.registration import load_env_creator

    check_highway_settings(scenario, {"config": config, "lidar_cells": lidar_cells, "lidar_range": lidar_range})
    spec = HIGHWAY_SCENARIOS[scenario]
    cfg = copy.deepcopy(spec.config)
    cfg["action"] = _continuous()
    cfg["observation"] = _lidar(lidar_cells, lidar_range)
    if config:
        cfg.update(copy.deepcopy(config))
    if render_mode != "human":
        cfg["offscreen_rendering"] = True
    creator = load_env_creator(spec.entry_point)
    env = creator(config=cfg, render_mode=render_mode)
    return RayDrivingWrapper(env, name=scenario)


def register_highway_envs() -> None:
    from gymnasium.envs.registration import register, registry

    for name in HIGHWAY_SCENARIOS:
        gid = gym_id(name)
        if gid not in registry:
            register(id=gid, entry_point="scenarios.highway:make_highway_env", kwargs={"scenario": name},
                     disable_env_checker=False)


class LaneFollower:
    """A reference driver for the highway-env scenarios: follow the current lane at a modest
    speed and brake for whatever the lidar sees ahead. ``driver(obs) -> [steering, throttle]``."""

    def __init__(self, env: gym.Env, target_speed: float | None = None):
        self.env = env
        self.target_speed = target_speed

    def reset(self) -> None:
        pass

    def __call__(self, obs) -> np.ndarray:
        base = self.env.unwrapped
        v = base.vehicle
        lane = v.lane
        lon, _ = lane.local_coordinates(v.position)
        # pure pursuit on the lane's centre, inverted through highway-env's bicycle model
        lookahead = max(6.0, 0.6 * float(v.speed))
        tx, ty = lane.position(lon + lookahead, 0.0)
        alpha = np.arctan2(ty - v.position[1], tx - v.position[0]) - v.heading
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        curvature = 2.0 * np.sin(alpha) / lookahead
        beta = np.arcsin(np.clip(curvature * v.LENGTH / 2, -1.0, 1.0))
        delta = np.arctan(2.0 * np.tan(beta))
        steer_range = base.action_type.steering_range[1]
        steering = float(np.clip(delta / steer_range, -1.0, 1.0))
        target = self.target_speed
        if target is None:
            target = float(min(getattr(lane, "speed_limit", None) or 20.0, 20.0))
        obs = np.asarray(obs, dtype=np.float32)
        cells = (obs.size - len(EGO_FEATURES)) // 2
        front = min(obs[0], obs[1], obs[cells - 1]) * LIDAR_RANGE if cells else LIDAR_RANGE
        if front < 25.0:
            target = min(target, max(0.0, (front - 8.0) * 0.6))
        accel_range = base.action_type.acceleration_range[1]
        throttle = float(np.clip(1.5 * (target - v.speed) / accel_range, -1.0, 1.0))
        return np.array([steering, throttle], dtype=np.float32)
