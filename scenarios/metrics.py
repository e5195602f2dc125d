"""Graded driving metrics, computed once at the end of a run from its per-step record
(:class:`scenarios.trajectory.TrajectoryRecorder`), in the spirit of nuPlan's: not only
"did it crash" but how well and how safely it drove.

| metric | unit | higher is better | how it is computed |
|---|---|---|---|
| ``progress_ratio`` | 1 | yes | metres covered along the centreline (``progress``) over the metres the reference line offers in the same simulated time: an idealised driver on the centreline, starting from rest at the start line, at the grip-limited speed profile (0.75 of the tyre grip ``mu * friction * g`` in corners, 0.55 of it to brake and to accelerate, capped at the car's top speed). highway-env: over the distance covered at the ego lane's speed limit (20 m/s when it has none). About 1 for a driver at the grip limit |
| ``min_ttc`` | s | yes | the smallest time to collision over the run, capped at ``TTC_HORIZON`` (5 s, also the value when nothing is ever on a collision course). At each step the ego's box and every actor's box (static obstacles; traffic cars) move on at their current velocities, without turning; the time to collision is when the boxes first overlap (exact, by the separating-axis test on four axes with linear motion); 0 while they touch |
| ``peak_lateral_accel`` | m/s^2 | no | the largest magnitude of the acceleration across the car's heading (what a passenger feels sideways), from second differences of the position at the policy rate, over the run up to its first collision (an impact is counted by ``collisions``, not as discomfort) |
| ``peak_jerk`` | m/s^3 | no | the largest magnitude of the jerk vector (third differences of the position at the policy rate), over the same part of the run |
| ``wall_margin_time`` | s | no | simulated seconds in which the car's outline was closer than ``WALL_MARGIN`` (0.5 m) to a wall or obstacle (the env's ``clearance``); a run without clearance (highway-env) has none |

A metric that an env cannot give is ``None`` (a criterion on it then fails as "not measured").
"""

from __future__ import annotations

import functools
import math

import numpy as np

TTC_HORIZON = 5.0  # s
WALL_MARGIN = 0.5  # m
G = 9.81
# the reference line's speed profile (the fractions of the grip budget drivesim's ReferenceDriver uses)
REF_CORNER_GRIP = 0.75
REF_LONG_GRIP = 0.55
HIGHWAY_REF_SPEED = 20.0  # m/s when a lane has no speed limit

__all__ = ["GRADED_METRICS", "graded_metrics", "time_to_collision", "reference_distance",
           "TTC_HORIZON", "WALL_MARGIN"]

# name -> (unit, higher is better)
GRADED_METRICS: dict[str, tuple[str, bool]] = {
    "progress_ratio": ("1", True),
    "min_ttc": ("s", True),
    "peak_lateral_accel": ("m/s^2", False),
    "peak_jerk": ("m/s^3", False),
    "wall_margin_time": ("s", False),
}


# -- time to collision --------------------------------------------------------------------

def _axes(heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors along and across a box of this heading, shape (..., 2) each."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def time_to_collision(ego: np.ndarray, actors: np.ndarray, horizon: float = TTC_HORIZON) -> np.ndarray:
    """Time until the ego's box first overlaps each actor's box, both moving on at constant
    velocity and heading; ``horizon`` where that does not happen within ``horizon`` s.

    ``ego``: ``(S, 7)``, ``actors``: ``(S, N, 7)``, rows ``[x, y, heading, vx, vy, length,
    width]`` (NaN rows are ignored). Returns ``(S, N)``. Separating axes: on each of the
    four box axes the gap between the projections changes linearly in time, so each axis
    gives an interval of overlap; the boxes overlap in the intersection of the four.
    """
    ego = np.asarray(ego, dtype=float)[:, None, :]  # (S, 1, 7)
    actors = np.asarray(actors, dtype=float)
    S, N = actors.shape[:2]
    if N == 0:
        return np.full((S, 0), horizon)
    e_u, e_n = _axes(ego[..., 2])
    a_u, a_n = _axes(actors[..., 2])
    e_u, e_n = np.broadcast_to(e_u, a_u.shape), np.broadcast_to(e_n, a_n.shape)
    dp = actors[..., 0:2] - ego[..., 0:2]  # (S, N, 2)
    dv = actors[..., 3:5] - ego[..., 3:5]
    enter = np.zeros((S, N))
    leave = np.full((S, N), horizon)
    for axis in (e_u, e_n, a_u, a_n):
        def half(u, n, box):
            return box[..., 5] / 2 * np.abs(np.sum(u * axis, -1)) + box[..., 6] / 2 * np.abs(np.sum(n * axis, -1))

        r = half(e_u, e_n, ego) + half(a_u, a_n, actors)
        p = np.sum(dp * axis, -1)
        q = np.sum(dv * axis, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-r - p) / q
            t2 = (r - p) / q
        lo = np.where(q == 0, np.where(np.abs(p) <= r, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(q == 0, np.where(np.abs(p) <= r, np.inf, -np.inf), np.maximum(t1, t2))
        enter = np.maximum(enter, lo)
        leave = np.minimum(leave, hi)
    hit = (enter <= leave) & np.all(np.isfinite(actors[..., :7]), axis=-1)
    return np.where(hit, np.clip(enter, 0.0, horizon), horizon)


def _min_ttc(a: dict, car_size) -> float | None:
    actors = a["actors"]
    ok = np.isfinite(a["x"]) & np.isfinite(a["heading"]) & np.isfinite(a["speed"])
    if not ok.any():
        return None
    if actors.shape[1] == 0:
        return TTC_HORIZON
    h = a["heading"][ok]
    v = a["speed"][ok]
    ego = np.stack([a["x"][ok], a["y"][ok], h, v * np.cos(h), v * np.sin(h),
                    np.full_like(h, car_size[0]), np.full_like(h, car_size[1])], axis=1)
    return float(time_to_collision(ego, actors[ok]).min())


# -- progress ratio -----------------------------------------------------------------------

def _curvature(points: np.ndarray) -> np.ndarray:
    """Unsigned curvature (1/m) at each vertex of a closed polyline: turn angle over the
    mean length of its two segments."""
    d = np.roll(points, -1, axis=0) - points
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = (ang - np.roll(ang, 1) + np.pi) % (2 * np.pi) - np.pi
    seg = np.hypot(d[:, 0], d[:, 1])
    return np.abs(turn) / np.maximum(0.5 * (seg + np.roll(seg, 1)), 1e-6)


@functools.lru_cache(maxsize=64)
def _profile(key: tuple, corner: float, longitudinal: float, v_max: float):
    """Cumulative time at each vertex of the lap from rest and of a flying lap."""
    points = np.asarray(key, dtype=float).reshape(-1, 2)
    k = _curvature(points)
    k = np.maximum.reduce([np.roll(k, j) for j in range(-3, 4)])  # look a few vertices either side
    seg = np.hypot(*(np.roll(points, -1, axis=0) - points).T)
    v = np.minimum(np.sqrt(corner / np.maximum(k, 1e-6)), v_max)
    n = len(v)
    for _ in range(2):  # braking: backwards, twice round the loop
        for i in range(n - 1, -1, -1):
            v[i] = min(v[i], math.sqrt(v[(i + 1) % n] ** 2 + 2 * longitudinal * seg[i]))
    laps = []
    for v_start in (0.0, None):
        u = v.copy()
        if v_start is not None:
            u[0] = v_start
        for i in range(1, n + 1):  # accelerating: forwards
            j = i % n
            u_j = min(v[j], math.sqrt(u[i - 1] ** 2 + 2 * longitudinal * seg[i - 1]))
            if j == 0:
                end = u_j
            else:
                u[j] = u_j
        speeds = np.append(u, end)
        dt = seg / np.maximum(0.5 * (speeds[:-1] + speeds[1:]), 1e-3)
        laps.append(np.concatenate([[0.0], np.cumsum(dt)]))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return s, laps[0], laps[1]


def reference_distance(centreline: np.ndarray, start_index: int, time: float, grip: float, v_max: float) -> float:
    """Metres along ``centreline`` (a closed polyline) that the reference line offers in
    ``time`` s from rest at vertex ``start_index`` (see the module docstring)."""
    pts = np.roll(np.asarray(centreline, dtype=float), -int(start_index), axis=0)
    s, t_first, t_flying = _profile(tuple(np.round(pts, 4).ravel().tolist()), REF_CORNER_GRIP * grip * G,
                                    REF_LONG_GRIP * grip * G, float(v_max))
    L = s[-1]
    if time <= t_first[-1]:
        return float(np.interp(time, t_first, s))
    rest = time - t_first[-1]
    laps, rem = divmod(rest, t_flying[-1])
    return float(L * (1 + laps) + np.interp(rem, t_flying, s))


def _progress_ratio(env, a: dict, info: dict) -> float | None:
    progress, time = info.get("progress"), info.get("time")
    if progress is None or time is None or not float(time) > 0:
        return None
    base = env.unwrapped
    track = getattr(base, "track", None)
    if track is not None and hasattr(track, "centerline"):
        car = base.car
        grip = float(getattr(car.p, "mu", 1.0)) * float(info.get("friction") or getattr(car, "friction", 1.0))
        x0, y0 = a["x"][0], a["y"][0]
        start = int(np.argmin(np.hypot(track.centerline[:, 0] - x0, track.centerline[:, 1] - y0)))
        ref = reference_distance(track.centerline, start, float(time), grip, float(car.p.max_speed))
    elif hasattr(base, "vehicle"):
        lane = getattr(base.vehicle, "lane", None)
        ref = float(getattr(lane, "speed_limit", None) or HIGHWAY_REF_SPEED) * float(time)
    else:
        return None
    return float(progress) / ref if ref > 0 else None


# -- comfort and margins -------------------------------------------------------------------

def _comfort(a: dict) -> tuple[float | None, float | None]:
    xy = np.stack([a["x"], a["y"]], axis=1)
    coll = a["collisions"]
    if np.isfinite(coll).any():
        first = np.flatnonzero(np.nan_to_num(coll, nan=0.0) > np.nan_to_num(coll[0], nan=0.0))
        if len(first):
            xy = xy[:first[0]]  # the position at a collision's step already has the impact in it
    t = a["time"]
    dt = float(np.nanmedian(np.diff(t))) if len(t) > 1 else math.nan
    if len(xy) < 3 or not np.all(np.isfinite(xy)) or not dt > 0:
        return None, None
    acc = (xy[2:] - 2 * xy[1:-1] + xy[:-2]) / dt ** 2  # at steps 1..n-2
    h = a["heading"][1:len(xy) - 1]
    lateral = -acc[:, 0] * np.sin(h) + acc[:, 1] * np.cos(h)
    peak_lat = float(np.max(np.abs(lateral)))
    if len(acc) < 2:
        return peak_lat, None
    jerk = np.diff(acc, axis=0) / dt
    return peak_lat, float(np.max(np.hypot(jerk[:, 0], jerk[:, 1])))


def _wall_margin_time(a: dict) -> float | None:
    c = a["clearance"]
    t = a["time"]
    if len(c) < 2 or not np.isfinite(c).any():
        return None
    dt = np.diff(t)
    near = c[1:] < WALL_MARGIN  # the clearance at the end of each step
    return float(np.sum(dt[near & np.isfinite(dt)]))


def graded_metrics(env, recorder, info: dict) -> dict[str, float | None]:
    """Every :data:`GRADED_METRICS` entry of one finished run (``info``: its last step's)."""
    a = recorder.arrays()
    peak_lat, peak_jerk = _comfort(a)
    return {
        "progress_ratio": _progress_ratio(env, a, info),
        "min_ttc": _min_ttc(a, recorder.car_size),
        "peak_lateral_accel": peak_lat,
        "peak_jerk": peak_jerk,
        "wall_margin_time": _wall_margin_time(a),
    }
