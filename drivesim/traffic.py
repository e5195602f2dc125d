"""Traffic: what the traffic cars are and how they behave, as data (the simulation of them
is :class:`drivesim.fleet.Fleet`).

``traffic=`` (an env keyword, or the ``traffic`` list of a track or scenario file) is either
an int N, N cars spread evenly around the track with the default behaviour, or a list of
tables, one a car::

    traffic = [
      {s = 120.0, offset = 0.0, speed = 8.0, behaviour = "calm"},
      {s = 300.0, behaviour = "stopped", offset = -3.0},
      {s = 450.0, behaviour = "aggressive", desired_speed = 30.0, time_headway = 0.6},
    ]

``s`` is metres along the centreline from its first point (wrapped), ``offset`` metres left
of the centreline (the car's own lateral position, to which it returns after passing),
``speed`` the speed at reset in m/s (default: the car's desired speed, limited by the
curve it stands in), ``behaviour`` a preset (:data:`PRESETS`) and every behaviour
parameter (:class:`Behaviour`) can be given beside it to override the preset's.

The behaviour model, per car at the policy rate: the IDM longitudinal law (Treiber)
``a = a_max (1 - (v/v0)^4 - (s*/s)^2)``, ``s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))``
on the nearest car ahead (the ego car included) within a lateral band; a curve speed limit
from the track's curvature; a MOBIL-like offset change (Kesting) to pass a slower car where
the road is wide enough: the own gain, less ``politeness`` times the new follower's loss,
must exceed ``change_threshold`` and the new follower must not brake harder than
``safe_braking``; pure pursuit along the offset path.

Bad input raises :class:`TrafficError` (a ``ValueError``) naming the key, e.g.
``traffic[2].time_headway: must be a number in [0.1, 10], got -1``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["Behaviour", "TrafficCar", "TrafficError", "PRESETS", "DEFAULT_PRESET", "BEHAVIOUR_FIELDS",
           "CAR_WIDTH", "max_offset", "parse_traffic", "idm_acceleration", "car_boxes_overlap", "curve_speeds"]


class TrafficError(ValueError):
    """A traffic specification that is not valid (names the key and the problem)."""


@dataclass(frozen=True)
class Behaviour:
    """One traffic car's driver (SI units). The kernel reads the fields in this order."""

    desired_speed: float = 20.0
    """IDM v0: the speed on a free straight road, m/s (0: a stopped, broken-down car)."""
    time_headway: float = 1.5
    """IDM T: the wanted time gap to the car ahead, s."""
    min_gap: float = 2.0
    """IDM s0: the bumper-to-bumper gap kept at a standstill, m."""
    max_accel: float = 1.5
    """IDM a_max, m/s^2."""
    comfort_brake: float = 2.0
    """IDM b: comfortable braking, m/s^2 (harder when needed, up to the tyres' grip)."""
    politeness: float = 0.3
    """MOBIL p: how much the new follower's loss counts against an offset change, 0..1."""
    change_threshold: float = 0.2
    """MOBIL: the least net gain (m/s^2) worth an offset change."""
    safe_braking: float = 4.0
    """MOBIL: a change is refused if the new follower would have to brake harder, m/s^2."""
    lateral_speed: float = 1.5
    """How fast the car moves across to a new offset, m/s."""
    corner_grip: float = 0.55
    """Share of the tyres' grip used for cornering speed, 0..1 (curve speed limit)."""
    overtake: bool = True
    """Whether the car changes offset to pass slower cars."""


BEHAVIOUR_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Behaviour))

#: field -> (low, high) accepted
_RANGES: dict[str, tuple[float, float]] = {
    "desired_speed": (0.0, 50.0),
    "time_headway": (0.1, 10.0),
    "min_gap": (0.0, 50.0),
    "max_accel": (0.1, 10.0),
    "comfort_brake": (0.1, 10.0),
    "politeness": (0.0, 1.0),
    "change_threshold": (0.0, 10.0),
    "safe_braking": (0.1, 20.0),
    "lateral_speed": (0.1, 10.0),
    "corner_grip": (0.05, 1.0),
}

#: ``calm`` keeps long gaps and drives slowly; ``aggressive`` keeps short gaps, accelerates
#: hard and barely minds others; ``stopped`` is a broken-down car that never moves by itself.
PRESETS: dict[str, Behaviour] = {
    "default": Behaviour(),
    "calm": Behaviour(desired_speed=14.0, time_headway=2.0, min_gap=3.0, max_accel=1.0, comfort_brake=1.5,
                      politeness=0.6, change_threshold=0.4, safe_braking=3.0, lateral_speed=1.0, corner_grip=0.4),
    "aggressive": Behaviour(desired_speed=28.0, time_headway=0.8, min_gap=1.0, max_accel=2.5, comfort_brake=3.0,
                            politeness=0.0, change_threshold=0.1, safe_braking=6.0, lateral_speed=2.5,
                            corner_grip=0.7),
    "stopped": Behaviour(desired_speed=0.0, overtake=False),
}
DEFAULT_PRESET = "default"

_CAR_KEYS = {"s", "offset", "speed", "behaviour"} | set(BEHAVIOUR_FIELDS)
#: the most traffic cars an env takes
MAX_CARS = 256


@dataclass(frozen=True)
class TrafficCar:
    """One traffic car at reset: ``s`` (m along the centreline, in [0, length)), ``offset``
    (m, left positive), ``speed`` (m/s), its ``behaviour`` and the preset's name."""

    s: float
    offset: float
    speed: float
    behaviour: Behaviour
    preset: str = DEFAULT_PRESET

    def behaviour_row(self) -> list[float]:
        return [float(v) for v in asdict(self.behaviour).values()]


def idm_acceleration(v, v0, gap, dv, T, s0, a_max, b):
    """The IDM acceleration (numpy, broadcasting; the reference for the compiled kernel):
    ``gap`` bumper to bumper (``inf`` for a free road), ``dv`` the closing speed."""
    v, v0, gap, dv = (np.asarray(x, dtype=np.float64) for x in (v, v0, gap, dv))
    with np.errstate(divide="ignore", invalid="ignore"):
        free = 1.0 - np.where(v > 0, v / np.where(v0 > 0, v0, 1.0), 0.0) ** 4
        star = s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(a_max * b)))
        inter = np.where(np.isfinite(gap), (star / np.maximum(gap, 0.05)) ** 2, 0.0)
    return np.where(v0 > 0, a_max * (free - inter), -b)


# -- parsing ------------------------------------------------------------------------------


def _err(src: str, key: str, problem: str) -> TrafficError:
    return TrafficError(f"{src}: {key}: {problem}")


def _number(src: str, key: str, value: Any, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _err(src, key, f"must be a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise _err(src, key, f"must be finite, got {v}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _err(src, key, f"must be a number in [{lo:g}, {hi:g}], got {v:g}")
    return v


def _behaviour(src: str, where: str, entry: Mapping[str, Any]) -> tuple[str, Behaviour]:
    name = entry.get("behaviour", DEFAULT_PRESET)
    if not isinstance(name, str) or name not in PRESETS:
        raise _err(src, f"{where}.behaviour", f"unknown preset {name!r} (presets: {', '.join(PRESETS)})")
    changes: dict[str, Any] = {}
    for key in BEHAVIOUR_FIELDS:
        if key not in entry:
            continue
        if key == "overtake":
            if not isinstance(entry[key], (bool, np.bool_)):
                raise _err(src, f"{where}.overtake", f"must be true or false, got {entry[key]!r}")
            changes[key] = bool(entry[key])
        else:
            changes[key] = _number(src, f"{where}.{key}", entry[key], *_RANGES[key])
    return name, replace(PRESETS[name], **changes)


#: a traffic car's width, metres (the ego car's default body)
CAR_WIDTH = 1.8


def max_offset(track, car_width: float = CAR_WIDTH) -> float:
    """How far from the centreline a traffic car's centre may stand, metres (0.3 m inside the wall)."""
    return track.half_width - car_width / 2 - 0.3


def parse_traffic(traffic: Any, track, src: str = "traffic", *, car_length: float = 4.5, car_width: float = CAR_WIDTH,
                  start_pose: tuple[float, float, float] | None = None) -> list[TrafficCar]:
    """Parse and place ``traffic`` (an int N or a list of tables) on ``track``.

    Refused with :class:`TrafficError` naming the key: an unknown key, a wrong type, an
    out-of-range value, a car outside the track or on top of another car, an obstacle or
    the ego car's start pose (``start_pose``; default the track's), and N cars that do not fit.
    """
    if traffic is None or (isinstance(traffic, (list, tuple)) and len(traffic) == 0):
        return []
    if start_pose is None:
        start_pose = track.start_pose
    max_off = max_offset(track, car_width)
    if isinstance(traffic, (int, np.integer)) and not isinstance(traffic, bool):
        cars = _spread(int(traffic), track, src, car_length, start_pose)
    elif isinstance(traffic, (list, tuple)):
        cars = []
        for i, entry in enumerate(traffic):
            where = f"traffic[{i}]"
            if not isinstance(entry, Mapping):
                raise _err(src, where, f"must be a table {{s, offset, speed, behaviour, ...}}, got {entry!r}")
            unknown = sorted(set(entry) - _CAR_KEYS)
            if unknown:
                raise _err(src, f"{where}.{unknown[0]}", f"unknown key (expected s, offset, speed, behaviour or one of "
                           f"{', '.join(BEHAVIOUR_FIELDS)})")
            if "s" not in entry:
                raise _err(src, f"{where}.s", "missing (metres along the centreline)")
            s = _number(src, f"{where}.s", entry["s"]) % track.length
            off = _number(src, f"{where}.offset", entry.get("offset", 0.0))
            if abs(off) > max_off:
                raise _err(src, f"{where}.offset", f"{off:g} m puts the car outside the track (at most "
                           f"{max(max_off, 0.0):.2f} m either side on a {track.width:g} m-wide track)")
            preset, beh = _behaviour(src, where, entry)
            speed = (_number(src, f"{where}.speed", entry["speed"], 0.0, 50.0) if "speed" in entry
                     else _start_speed(track, s, beh))
            cars.append(TrafficCar(s, off, speed, beh, preset))
        if len(cars) > MAX_CARS:
            raise _err(src, "traffic", f"{len(cars)} cars: at most {MAX_CARS}")
    else:
        raise _err(src, "traffic", f"must be an int (number of cars) or a list of tables, got "
                   f"{type(traffic).__name__} {traffic!r}")
    _check_clear(cars, track, src, car_length, car_width, start_pose)
    return cars


def curve_speeds(track, mu: float = 1.0, brake_share: float = 0.6) -> np.ndarray:
    """Per centreline vertex, the fastest speed the whole grip ``mu * g`` allows through the
    curve there (curvature over +-3 vertices) and before the curves ahead (braking at
    ``brake_share`` of the grip); a car scales it by ``sqrt(corner_grip)`` (speed squared is
    proportional to the acceleration used). Cached on the track per ``mu``."""
    cache = track.__dict__.setdefault("_curve_speeds", {})
    key = (round(mu, 12), brake_share)
    if key in cache:
        return cache[key]
    k = np.abs(track.curvature)
    k = np.maximum.reduce([np.roll(k, j) for j in range(-3, 4)])
    v = np.minimum(np.sqrt(mu * 9.81 / np.maximum(k, 1e-6)), 50.0).tolist()
    seg = track.seg_len.tolist()
    a = brake_share * mu * 9.81
    n = len(v)
    for _ in range(2):
        for i in range(n - 1, -1, -1):
            j = (i + 1) % n
            lim = math.sqrt(v[j] * v[j] + 2 * a * seg[i])
            if lim < v[i]:
                v[i] = lim
    cache[key] = out = np.array(v)
    return out


def _start_speed(track, s: float, beh: Behaviour) -> float:
    """A car's speed at reset: its desired speed, limited by the curves it stands in and
    brakes for (on dry asphalt)."""
    i = int(np.searchsorted(track.cum_s, s, side="right") - 1) % len(track.centerline)
    return float(min(beh.desired_speed, math.sqrt(beh.corner_grip) * curve_speeds(track)[i]))


def _spread(n: int, track, src: str, car_length: float, start_pose) -> list[TrafficCar]:
    if n < 0 or n > MAX_CARS:
        raise _err(src, "traffic", f"must be between 0 and {MAX_CARS} cars, got {n}")
    if n == 0:
        return []
    spacing = track.length / (n + 1)
    need = car_length + 4.0
    if spacing < need:
        raise _err(src, "traffic", f"{n} cars cannot be placed on a {track.length:.0f} m track: they would be "
                   f"{spacing:.1f} m apart, less than {need:g} m (at most {int(track.length // need) - 1} cars)")
    _, s_start, _ = track.project(start_pose[0], start_pose[1])
    beh = PRESETS[DEFAULT_PRESET]
    cars = []
    for k in range(n):
        s = (s_start + spacing * (k + 1)) % track.length
        s = _free_s(track, s, spacing / 2, car_length, src, f"traffic (car {k})")
        cars.append(TrafficCar(s, 0.0, _start_speed(track, s, beh), beh, DEFAULT_PRESET))
    return cars


def _free_s(track, s: float, slack: float, car_length: float, src: str, where: str) -> float:
    """``s`` moved forward (by at most ``slack``) until a car on the centreline there is
    clear of every obstacle."""
    step = 1.0
    for k in range(int(slack / step) + 1):
        trial = (s + k * step) % track.length
        box = _box_at(track, trial, 0.0, car_length, CAR_WIDTH)
        if not any(car_boxes_overlap(box, ob.corners(), 0.5) for ob in track.obstacles):
            return trial
    raise _err(src, where, f"cannot be placed near s = {s:.0f} m: obstacles block the centreline")


def _box_at(track, s: float, offset: float, length: float, width: float) -> np.ndarray:
    x, y, h = track.point_at(s, offset)
    c, sn = math.cos(h), math.sin(h)
    hl, hw = length / 2, width / 2
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, -sn], [sn, c]]).T + np.array([x, y])


def car_boxes_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two convex polygons (corners (k, 2)) come closer than ``margin`` (separating
    axis test on both polygons' edge normals)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        pa = a @ normals.T
        pb = b @ normals.T
        if np.any((pa.max(axis=0) + margin < pb.min(axis=0)) | (pb.max(axis=0) + margin < pa.min(axis=0))):
            return False
    return True


def _check_clear(cars: Sequence[TrafficCar], track, src: str, length: float, width: float, start_pose) -> None:
    boxes = [_box_at(track, c.s, c.offset, length, width) for c in cars]
    sx, sy, sh = start_pose
    c, sn = math.cos(sh), math.sin(sh)
    hl, hw = length / 2, width / 2
    ego = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]]) @ np.array([[c, -sn], [sn, c]]).T + [sx, sy]
    centres = np.array([b.mean(axis=0) for b in boxes]) if boxes else np.zeros((0, 2))
    for i, box in enumerate(boxes):
        where = f"traffic[{i}]"
        if car_boxes_overlap(box, ego, 1.0):
            raise _err(src, where, f"s = {cars[i].s:g} m is on top of the ego car's start pose ({sx:g}, {sy:g})")
        for j, ob in enumerate(track.obstacles):
            if car_boxes_overlap(box, ob.corners(), 0.3):
                raise _err(src, where, f"s = {cars[i].s:g} m, offset {cars[i].offset:g} m is on top of obstacle {j}")
        near = np.flatnonzero(np.hypot(*(centres[:i] - centres[i]).T) < length + width)
        for j in near:
            if car_boxes_overlap(box, boxes[j], 0.3):
                raise _err(src, where, f"s = {cars[i].s:g} m, offset {cars[i].offset:g} m is on top of "
                           f"traffic[{j}] (s = {cars[j].s:g} m, offset {cars[j].offset:g} m)")
