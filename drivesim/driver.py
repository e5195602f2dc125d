"""A classical reference driver: pure pursuit on the centreline with curvature-based speed
control, steering around obstacles. It proves tracks drivable and gives a lap-time baseline.

    env = gymnasium.make("drivesim:drivesim/Track-v0", track="oval")
    driver = drivesim.ReferenceDriver(env)
    obs, info = env.reset(seed=0)
    driver.reset()
    obs, reward, terminated, truncated, info = env.step(driver(obs))
"""

from __future__ import annotations

import math

import numpy as np

from .car import G
from .polyline import vertex_curvature
from .tracks import Track

__all__ = ["ReferenceDriver"]


class ReferenceDriver:
    """Pure pursuit + speed control, reading the (possibly wrapped) env's car and track.

    Args:
        env: a drivesim env (``env.unwrapped`` must be a :class:`drivesim.env.DriveEnv`).
        lat_accel: fraction of the grip budget ``mu * friction * g`` used in corners.
        brake_accel: fraction of it used when braking for a corner.
        max_speed: speed cap, m/s.
        lookahead: ``(base m, s, min m, max m)``: lookahead = clip(base + s * speed, min, max).

    ``driver(obs) -> np.ndarray`` of shape (2,), float32 (the observation is not used: the
    driver reads the car's state from the env); ``driver.reset()`` forgets the last position.
    """

    def __init__(self, env, lat_accel: float = 0.75, brake_accel: float = 0.55, max_speed: float = 40.0,
                 lookahead: tuple[float, float, float, float] = (3.0, 0.45, 5.0, 22.0)):
        self.env = env
        self.lat_accel = lat_accel
        self.brake_accel = brake_accel
        self.max_speed = max_speed
        self.lookahead = lookahead
        self._track: Track | None = None
        self._obstacles: list | None = None
        self._friction: float | None = None
        self._idx = None

    @property
    def _sim(self):
        return self.env.unwrapped

    def reset(self) -> None:
        self._idx = None

    # -- planning ----------------------------------------------------------------------
    def _plan(self) -> None:
        sim = self._sim
        track: Track = sim.track
        self._track = track
        self._obstacles = list(sim.obstacles)
        car = sim.car.p
        n = len(track.centerline)
        s = track.cum_s[:-1]
        L = track.length
        offset = np.zeros(n)
        hw = track.half_width
        margin = 1.5  # wanted gap between the car's side and an obstacle, m
        need = car.width / 2 + margin
        for ob in self._obstacles:
            corners = ob.corners()
            ss, ls = [], []
            for cx, cy in corners:
                _, sc, lc = track.project(cx, cy)
                ss.append(sc)
                ls.append(lc)
            ss = np.unwrap(np.array(ss) * (2 * np.pi / L)) * (L / (2 * np.pi))
            s_lo, s_hi = ss.min(), ss.max()
            l_lo, l_hi = min(ls), max(ls)
            if l_lo > need or l_hi < -need or l_lo > hw or l_hi < -hw:
                continue  # clear of the centreline path
            left_gap = hw - l_hi
            right_gap = l_lo + hw
            if left_gap >= right_gap:
                target = min(l_hi + left_gap / 2, hw - need)
                target = max(target, l_hi + need)
            else:
                target = max(l_lo - right_gap / 2, -hw + need)
                target = min(target, l_lo - need)
            ramp = 25.0
            for i in range(n):
                ds_lo = (s[i] - (s_lo - 4.0) + L / 2) % L - L / 2  # signed distance past the start
                ds_hi = (s[i] - (s_hi + 4.0) + L / 2) % L - L / 2
                if ds_lo >= 0 and ds_hi <= 0:
                    w = 1.0
                elif -ramp < ds_lo < 0:
                    w = 0.5 - 0.5 * math.cos(math.pi * (ds_lo + ramp) / ramp)
                elif 0 < ds_hi < ramp:
                    w = 0.5 + 0.5 * math.cos(math.pi * ds_hi / ramp)
                else:
                    continue
                if abs(target * w) > abs(offset[i]):
                    offset[i] = target * w
        path = track.centerline + track.normals * offset[:, None]
        self._path = path
        self._px = path[:, 0].tolist()
        self._py = path[:, 1].tolist()
        d = np.roll(path, -1, axis=0) - path
        seg = np.hypot(d[:, 0], d[:, 1])
        self._seg = seg.tolist()
        # curvature-limited speeds, smoothed, then a backward braking pass (twice round)
        k = np.abs(vertex_curvature(path))
        k = np.maximum.reduce([np.roll(k, j) for j in range(-3, 4)])
        self._friction = sim.car.friction
        mu = car.mu * self._friction
        a_lat = self.lat_accel * mu * G
        a_brk = self.brake_accel * mu * G
        v = np.minimum(np.sqrt(a_lat / np.maximum(k, 1e-6)), self.max_speed)
        for _ in range(2):
            for i in range(n - 1, -1, -1):
                j = (i + 1) % n
                v[i] = min(v[i], math.sqrt(v[j] ** 2 + 2 * a_brk * seg[i]))
        self._v = v.tolist()
        self._n = n

    def _nearest(self, x: float, y: float) -> int:
        px, py, n = self._px, self._py, self._n
        if self._idx is None:
            d = np.hypot(self._path[:, 0] - x, self._path[:, 1] - y)
            return int(np.argmin(d))
        best, bi = 1e18, self._idx
        for j in range(self._idx - 3, self._idx + 12):
            i = j % n
            d = (px[i] - x) ** 2 + (py[i] - y) ** 2
            if d < best:
                best, bi = d, i
        if best > 100.0:  # more than 10 m off: the env was reset without driver.reset()
            d = np.hypot(self._path[:, 0] - x, self._path[:, 1] - y)
            return int(np.argmin(d))
        return bi

    # -- acting ------------------------------------------------------------------------
    def __call__(self, obs=None) -> np.ndarray:
        sim = self._sim
        if sim.track is not self._track or sim.car.friction != self._friction or list(sim.obstacles) != self._obstacles:
            self._plan()
            self._idx = None
        car = sim.car
        p = car.p
        body = car.body
        x, y = body.position
        h = body.angle
        v = car.speed
        c, s = math.cos(h), math.sin(h)
        i = self._nearest(x, y)
        self._idx = i
        base, per_s, lo, hi = self.lookahead
        ld = min(max(base + per_s * abs(v), lo), hi)
        # rear axle
        rx, ry = x - p.cg_to_rear * c, y - p.cg_to_rear * s
        n = self._n
        j = i
        acc = 0.0
        while acc < ld:
            acc += self._seg[j]
            j = (j + 1) % n
            if j == i:
                break
        tx, ty = self._px[j] - rx, self._py[j] - ry
        alpha = math.atan2(-tx * s + ty * c, tx * c + ty * s)
        dist = math.hypot(tx, ty)
        delta = math.atan2(2.0 * p.wheelbase * math.sin(alpha), max(dist, 1e-3))
        steer = max(-1.0, min(1.0, delta / p.max_steer))
        # speed target: the slowest planned speed over the next ~0.6 s
        horizon = max(4.0, 0.6 * abs(v))
        vt = self._v[i]
        j, acc = i, 0.0
        while acc < horizon:
            acc += self._seg[j]
            j = (j + 1) % n
            vt = min(vt, self._v[j])
        throttle = max(-1.0, min(1.0, 0.6 * (vt - v)))
        return np.array([steer, throttle], dtype=np.float32)
