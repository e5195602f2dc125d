"""Per-step trajectory records of a run: what the graded metrics and the HTML report read.

A :class:`TrajectoryRecorder` appends one tuple per step (time, x, y, heading, speed,
clearance, cumulative collisions, progress) to a Python list, the cheapest thing a step can
do (well under a microsecond next to a drivesim step of a few hundred), and turns the list
into numpy arrays once, at the end. It reads the env, never changes it: the trajectory hash
and the run are the same with or without it.

Other road users (for the time to collision) are *actors*, rows of
``[x, y, heading, vx, vy, length, width]`` (metres, radians, m/s):

- a drivesim env's static obstacles, read once from ``env.unwrapped.track.obstacles``;
- moving actors, read at every step from ``env.unwrapped.actor_states()`` when the env has
  that method (an ``(N, 7)`` array in the layout above; this is how drivesim's traffic
  feeds the metric), or from highway-env's ``road.vehicles`` (every vehicle but the ego).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

ACTOR_COLUMNS = ("x", "y", "heading", "vx", "vy", "length", "width")
STEP_COLUMNS = ("time", "x", "y", "heading", "speed", "clearance", "collisions", "progress")
CAR_SIZE_DEFAULT = (4.5, 1.8)


def _box_row(x, y, heading, vx, vy, length, width) -> list[float]:
    return [float(x), float(y), float(heading), float(vx), float(vy), float(length), float(width)]


class _Family:
    """How to read the ego's pose and the actors from one family of envs."""

    name = "other"

    def __init__(self, env):
        self.base = env.unwrapped

    def reset(self) -> None:
        pass

    def pose(self) -> tuple[float, float, float] | None:
        return None

    def car_size(self) -> tuple[float, float]:
        return CAR_SIZE_DEFAULT

    def static_actors(self) -> np.ndarray:
        return np.zeros((0, 7))

    def moving_actors(self) -> np.ndarray | None:
        return None

    def world(self, xy: np.ndarray) -> dict:
        return {}


class _Drivesim(_Family):
    name = "drivesim"

    def __init__(self, env):
        super().__init__(env)
        self._actor_states = getattr(self.base, "actor_states", None)
        self._read = None

    def reset(self):
        car = self.base.car  # a random-track env builds a new car at each reset
        self._read = getattr(car, "read_state", None) or (lambda: (*car.body.position, car.body.angle, 0.0))

    def pose(self):
        x, y, h, _ = self._read()  # one cheap read of the pymunk body
        return x, y, h

    def car_size(self):
        p = self.base.car.p
        return float(p.length), float(p.width)

    def static_actors(self):
        rows = []
        for ob in self.base.track.obstacles:
            c = np.asarray(ob.corners(), dtype=float)  # 4 corners in order round the box
            centre = c.mean(axis=0)
            along = c[1] - c[0]
            across = c[2] - c[1]
            rows.append(_box_row(centre[0], centre[1], math.atan2(along[1], along[0]), 0.0, 0.0,
                                 np.hypot(*along), np.hypot(*across)))
        return np.asarray(rows, dtype=float).reshape(-1, 7)

    def moving_actors(self):
        if self._actor_states is None:
            return None
        return np.asarray(self._actor_states(), dtype=float).reshape(-1, 7)

    def world(self, xy):
        track = self.base.track
        left, right = track.edges()
        return {"kind": "track", "name": str(getattr(track, "name", "")),
                "edges": [np.asarray(left, dtype=np.float32), np.asarray(right, dtype=np.float32)],
                "obstacles": [np.asarray(ob.corners(), dtype=np.float32) for ob in track.obstacles]}


class _Highway(_Family):
    name = "highway-env"

    def pose(self):
        v = self.base.vehicle
        return float(v.position[0]), float(v.position[1]), float(v.heading)

    def car_size(self):
        v = self.base.vehicle
        return float(v.LENGTH), float(v.WIDTH)

    def moving_actors(self):
        ego = self.base.vehicle
        rows = [_box_row(v.position[0], v.position[1], v.heading, v.velocity[0], v.velocity[1], v.LENGTH, v.WIDTH)
                for v in self.base.road.vehicles if v is not ego]
        return np.asarray(rows, dtype=float).reshape(-1, 7)

    def world(self, xy):
        """The edges of every lane, sampled where the ego drove (highway lanes run for km)."""
        lo = xy.min(axis=0) - 40.0
        hi = xy.max(axis=0) + 40.0
        lines = []
        try:
            lanes = self.base.road.network.lanes_list()
        except Exception:
            lanes = []
        for lane in lanes:
            length = float(getattr(lane, "length", 0.0) or 0.0)
            if not math.isfinite(length) or length <= 0:
                continue
            s = np.linspace(0.0, length, max(2, min(400, int(length / 2.0))))
            for side in (-0.5, 0.5):
                try:
                    pts = np.array([lane.position(si, side * lane.width_at(si)) for si in s], dtype=float)
                except Exception:
                    continue
                keep = np.all((pts >= lo) & (pts <= hi), axis=1)
                if keep.sum() >= 2:
                    lines.append(pts[keep].astype(np.float32))
        return {"kind": "lanes", "name": "", "lines": lines, "obstacles": []}


def _family(env) -> _Family:
    module = type(env.unwrapped).__module__
    if module.startswith("drivesim"):
        return _Drivesim(env)
    if hasattr(env.unwrapped, "road") and hasattr(env.unwrapped, "vehicle"):
        return _Highway(env)
    return _Family(env)


class TrajectoryRecorder:
    """Record one run: call :meth:`reset` after ``env.reset``, :meth:`step` after every
    ``env.step`` (with that step's info), then :meth:`arrays` (or :meth:`finish` for the
    report's copy, with the world geometry)."""

    def __init__(self, env, keep_rays: bool = False):
        self.env = env
        self.keep_rays = keep_rays  # the observation's ray fractions, for the clips' pose replay
        self.rays: list = []
        self.family = _family(env)
        self.rows: list[tuple] = []
        self.actor_steps: list[np.ndarray] = []
        self.static_actors = np.zeros((0, 7))
        self.car_size = CAR_SIZE_DEFAULT

    def reset(self, info: dict, obs=None) -> None:
        self.rows.clear()
        self.actor_steps.clear()
        self.rays.clear()
        self.family.reset()
        self.static_actors = self.family.static_actors()
        self.car_size = self.family.car_size()
        self._pose = self.family.pose if self.family.pose() is not None else (lambda: (None, None, None))
        self._moving = self.family.moving_actors if self.family.moving_actors() is not None else None
        n = getattr(getattr(self.env.unwrapped, "config", None), "num_rays", None)
        self._num_rays = n if self.keep_rays and self.family.name == "drivesim" and n else None
        self.step(info, obs)

    def step(self, info: dict, obs=None) -> None:
        # the hot path: one tuple per step (None becomes NaN in arrays())
        x, y, h = self._pose()
        get = info.get
        self.rows.append((get("time"), x, y, h, get("speed"), get("clearance"), get("collisions"), get("progress")))
        if self._moving is not None:
            self.actor_steps.append(self._moving())
        if self._num_rays is not None and obs is not None:
            self.rays.append(obs[:self._num_rays])

    def arrays(self) -> dict[str, np.ndarray]:
        """One float array per :data:`STEP_COLUMNS` entry (NaN where the env gives nothing),
        plus ``actors``: ``(steps, N, 7)`` (static obstacles and moving actors side by side)."""
        table = np.array(self.rows, dtype=float).reshape(-1, len(STEP_COLUMNS))
        out = {name: table[:, i] for i, name in enumerate(STEP_COLUMNS)}
        steps = len(table)
        static = np.broadcast_to(self.static_actors, (steps,) + self.static_actors.shape)
        if self.actor_steps and len(self.actor_steps) == steps:
            width = max(len(a) for a in self.actor_steps)
            moving = np.full((steps, width, 7), np.nan)
            for i, a in enumerate(self.actor_steps):
                moving[i, :len(a)] = a
            out["actors"] = np.concatenate([static, moving], axis=1)
        else:
            out["actors"] = static
        return out

    def finish(self) -> dict[str, Any]:
        """The report's copy: positions, speed, clearance, time (float32) and the world to draw."""
        a = self.arrays()
        xy = np.stack([a["x"], a["y"]], axis=1)
        finite = xy[np.all(np.isfinite(xy), axis=1)]
        world = self.family.world(finite) if len(finite) else {}
        out = {"family": self.family.name, "car_size": self.car_size, "world": world,
               "moving_actors": bool(self.actor_steps), **{k: a[k].astype(np.float32) for k in STEP_COLUMNS}}
        if self.rays and len(self.rays) == len(self.rows):
            out["rays"] = np.asarray(self.rays, dtype=np.float32)
        if self.family.name == "highway-env":
            out["actors"] = a["actors"].astype(np.float32)  # the other cars, for the clip's replay
        return out
