"""Domain randomisation: the world's conditions drawn afresh at every reset, reproducibly.

``randomize=`` (a keyword of both drivesim envs) is ``"none"`` (the default: nothing is drawn,
so every recorded trajectory is unchanged), ``"mild"``, ``"full"``, or a table of ranges::

    gym.make("drivesim/RandomTrack-v0", randomize="full")
    gym.make("drivesim/RandomTrack-v0", randomize={"base": "mild", "friction": [0.2, 0.4]})

A range is ``[low, high]`` (uniform; integers inclusive) or one number (fixed). ``base``
names a preset that the table extends; keys it does not give are not randomised.

| key                 | unit          | what is drawn at each reset                                   |
|---------------------|---------------|---------------------------------------------------------------|
| `track_scale`       | x track size  | the track scaled by this factor (0.5 <= x <= 3), the same width: above 1 longer straights and wider bends; below 1 tighter bends, down to half the width + 2 m of radius (the builtin hairpins: 7.5 m on a 10 m road) |
| `width_scale`       | x track width | the track's width times this (0 < x <= 2): below 1 narrowed; above 1 widened about its centreline, as far as its bends and side-by-side stretches leave room (:mod:`drivesim.resize`) |
| `friction`          | x dry asphalt | tyre grip multiplier                                          |
| `sensor_noise`      | m             | std of the Gaussian noise on every ray                        |
| `sensor_dropout`    | probability   | a ray reads maximum range                                     |
| `action_delay`      | policy steps  | actuator delay (one step is 1/policy_hz s: 50 ms by default)  |
| `obstacles`         | count         | boxes placed on the track, beside a free 5 m lane             |
| `obstacle_size`     | m             | each box's length and width (default 0.5 to 1.5 m)            |
| `traffic`           | count         | traffic cars spread around the track                          |
| `traffic_speed`     | m/s           | each traffic car's desired speed                              |
| `traffic_behaviour` | weights       | behaviour mix, e.g. ``{calm = 3, aggressive = 1}``            |
| `stopped_in_lane`   | probability   | a ``stopped`` car stands in the road, beside a free 5 m lane, not on the shoulder |
| `obstacle_centred`  | probability   | a box stands astride the centreline where the road leaves the free 5 m lane beside it |
| `obstacle_cluster`  | probability   | the episode's boxes stand in one stretch, 25-37.5 m apart (road works, a spilled load), not spread round the lap |
| `obstacle_slalom`   | probability   | the episode has a slalom instead: 4-8 boxes in one stretch as above, on alternate sides of the road |

The presets, and the real conditions they stand for:

| key               | `"mild"`      | `"full"`       | why |
|-------------------|---------------|----------------|-----|
| `width_scale`     | 0.85 - 1.0    | 0.6 - 1.0      | generated tracks are 10-14 m wide, race-circuit widths; full reaches 6-8.4 m, a two-lane country road (the builtin `narrow` scenario is 6 m) |
| `friction`        | 0.7 - 1.0     | 0.3 - 1.0      | a tyre's peak grip is ~0.9-1.0 on dry asphalt and ~0.5-0.7 on wet; mild is dry to damp, full reaches packed snow (~0.3, the `ice` scenario); glare ice (~0.1-0.2) is left out because no driver laps a generated track on it within the 2000-step limit |
| `sensor_noise`    | 0 - 0.05 m    | 0 - 0.5 m      | automotive lidars measure range to ~2-3 cm (1 sigma) in clear air; rain, spray and dust scatter returns by decimetres (the `noisy-sensors` scenario: 0.5 m) |
| `sensor_dropout`  | 0 - 0.01      | 0 - 0.1        | dark or wet surfaces and spray return no echo; ~1 % of beams in clear air, ~10 % in heavy spray |
| `action_delay`    | 0 - 1 steps   | 0 - 2 steps    | drive-by-wire steering and throttle answer in ~20-100 ms (0-100 ms here); the 150 ms of the `delayed-actuation` scenarios is beyond what the reference driver handles at speed |
| `obstacles`       | 0 - 2         | 0 - 5          | debris, a cone or a lost load on the road |
| `obstacle_size`   | 0.5 - 1.0 m   | 0.5 - 2.0 m    | a traffic cone or tyre (0.5 m) to a fallen pallet or crate (2 m) |
| `traffic`         | 0 - 2 cars    | 0 - 5 cars     | an empty road to light traffic; with more cars on a 6-8 m road the traffic queues behind a slow car and a lap no longer fits in 2000 steps |
| `traffic_speed`   | 10 - 15 m/s   | 8 - 20 m/s     | the cars' desired speeds: 36-54 km/h, a town road; full 29-72 km/h |
| `traffic_behaviour` | calm        | calm 6 : aggressive 3 : stopped 1 | aggressive drivers follow close and pass; now and then a car broken down on the shoulder |

``track_scale`` (:mod:`drivesim.resize`), ``stopped_in_lane``, ``obstacle_centred``, ``obstacle_cluster`` and ``obstacle_slalom`` are in neither preset (so
their draws are unchanged); a training table adds them
(``{"base": "full", "track_scale": [1, 2]}``): generated tracks are 0.5-1 km round with bends
of 12 m radius and more, where nothing is learnt above about 25 m/s; enlarged, they hold the
long fast sweeps of a circuit like the builtin ``flow`` (2.4 km, laps at 34 m/s); shrunk
(``[0.6, 1]``), their bends tighten towards the hairpins circuit's.

Reproducibility: at each reset the env takes one draw from ``self.np_random`` and seeds a
fresh generator with it and the track's name (``numpy.random.default_rng([draw,
track_key(name)])``); every value above comes from that generator in the fixed order of the
table. So on ``RandomTrack-v0`` the draws follow from the reset seed alone, and on
``Track-v0`` with ``track="random:SEED"`` (held-out evaluation, SEED >= 1,000,000) they are a
function of SEED and the reset seed: every driver evaluated with the same episode seed meets
the same conditions on the same held-out track, and different tracks get different ones.
``info["randomization"]`` reports what was drawn (``{}`` with ``"none"``).

Traffic cars (see :mod:`drivesim.traffic`) replace the track's own traffic for the episode;
they are spread round the track clear of the start, in the middle half of the road, and a
``stopped`` car stands on the shoulder (or, with ``stopped_in_lane``, now and then in the road,
placed as a box is: on a road too narrow for it and a free lane, on the shoulder). The traffic model does not steer round boxes, so when
a table randomises both obstacles and traffic, each episode draws one of the two (even odds):
with both, traffic queued behind the boxes and the reference driver lapped 20-45 % of the
held-out tracks cleanly; with one or the other it laps them (see the README).

Why this module is long: its docstring is the reference of every key and preset (some 70 lines),
and every draw stays in this one module, where their fixed order can be read.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import numpy as np

from .config import EnvConfigError
from .resize import narrowed, scaled, widened
from .tracks import Obstacle, Track
from .traffic import CAR_WIDTH, max_offset

__all__ = ["Randomization", "WorldDraw", "PRESETS", "BEHAVIOURS", "PASSING_LANE", "track_key"]

#: traffic behaviour presets a mix may name (the traffic model's presets)
BEHAVIOURS = ("calm", "aggressive", "stopped")
#: a randomised obstacle always leaves a free lane this wide beside it, metres
PASSING_LANE = 5.0
#: no obstacle or traffic car is placed from this far behind the start to this far ahead, metres
START_CLEAR_BEHIND = 15.0
START_CLEAR_AHEAD = 40.0
#: randomised obstacles (and traffic cars) keep at least this far apart along the track, metres
MIN_SPACING = 25.0
#: ``obstacle_slalom``: how many boxes a slalom has (inclusive), the gates of a driving test's slalom
SLALOM_BOXES = (4, 8)

PRESETS: dict[str, dict[str, Any]] = {
    "none": {},
    "mild": {
        "width_scale": (0.85, 1.0), "friction": (0.7, 1.0), "sensor_noise": (0.0, 0.05),
        "sensor_dropout": (0.0, 0.01), "action_delay": (0, 1), "obstacles": (0, 2), "obstacle_size": (0.5, 1.0),
        "traffic": (0, 2), "traffic_speed": (10.0, 15.0), "traffic_behaviour": {"calm": 1.0},
    },
    "full": {
        "width_scale": (0.6, 1.0), "friction": (0.3, 1.0), "sensor_noise": (0.0, 0.5),
        "sensor_dropout": (0.0, 0.1), "action_delay": (0, 2), "obstacles": (0, 5), "obstacle_size": (0.5, 2.0),
        "traffic": (0, 5), "traffic_speed": (8.0, 20.0),
        "traffic_behaviour": {"calm": 6.0, "aggressive": 3.0, "stopped": 1.0},
    },
}

# key -> (integer?, low bound, low bound open?, high bound): the values a range may take
_BOUNDS: dict[str, tuple[bool, float, bool, float]] = {
    "track_scale": (False, 0.5, False, 3.0),
    "width_scale": (False, 0.0, True, 2.0),
    "friction": (False, 0.0, True, 2.0),
    "sensor_noise": (False, 0.0, False, 5.0),
    "sensor_dropout": (False, 0.0, False, 1.0),
    "action_delay": (True, 0, False, 20),
    "obstacles": (True, 0, False, 20),
    "obstacle_size": (False, 0.0, True, 5.0),
    "traffic": (True, 0, False, 32),
    "traffic_speed": (False, 0.0, False, 40.0),
    "stopped_in_lane": (False, 0.0, False, 1.0),
    "obstacle_centred": (False, 0.0, False, 1.0),
    "obstacle_cluster": (False, 0.0, False, 1.0),
    "obstacle_slalom": (False, 0.0, False, 1.0),
}
#: the env settings a randomisation replaces (they may not be set as keywords as well)
OVERRIDES = {"friction": "friction", "sensor_noise": "sensor_noise", "sensor_dropout": "sensor_dropout",
             "action_delay": "action_delay", "traffic": "traffic", "traffic_speed": "traffic",
             "traffic_behaviour": "traffic"}


def _error(key: str, value: Any, why: str) -> EnvConfigError:
    """The error for one key of a table: ``key`` is ``"randomize"`` (the setting), the message
    names the table's key too (``drivesim: randomize.friction=[1.0, 0.5]: low must be <= high``)."""
    return EnvConfigError("randomize", value, f"{key}={value!r}: {why}", f"drivesim: randomize.{key}={value!r}: {why}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _parse_range(key: str, value: Any) -> tuple[float, float] | tuple[int, int]:
    integer, lo, lo_open, hi = _BOUNDS[key]
    pair = value if isinstance(value, (list, tuple)) else (value, value)
    kind = "whole numbers" if integer else "numbers"
    if len(pair) != 2 or not all(_is_number(v) for v in pair):
        raise _error(key, value, f"must be a number or [low, high] of {kind}")
    if integer and not all(float(v).is_integer() for v in pair):
        raise _error(key, value, "must be whole numbers")
    a, b = (int(v) for v in pair) if integer else (float(v) for v in pair)
    if a > b:
        raise _error(key, value, "low must be <= high")
    if a < lo or (lo_open and a == lo) or b > hi:
        raise _error(key, value, f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    return a, b


def _parse_mix(value: Any) -> tuple[tuple[str, float], ...]:
    key = "traffic_behaviour"
    if isinstance(value, str):
        value = {value: 1.0}
    if not isinstance(value, Mapping) or not value:
        raise _error(key, value, f"must be a behaviour name or a table of weights over {', '.join(BEHAVIOURS)}")
    for name, w in value.items():
        if name not in BEHAVIOURS:
            raise _error(key, value, f"unknown behaviour {name!r} (known: {', '.join(BEHAVIOURS)})")
        if not _is_number(w) or w < 0:
            raise _error(key, value, f"weight of {name!r} must be a number >= 0")
    if sum(float(w) for w in value.values()) <= 0:
        raise _error(key, value, "the weights must not all be 0")
    return tuple((name, float(w)) for name, w in value.items())


def track_key(name: str) -> int:
    """A stable 64-bit key for a track name (the same in every process, unlike ``hash``)."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


@dataclass(frozen=True)
class Randomization:
    """Parsed ``randomize=`` setting: the ranges to draw from (``None``: not randomised)."""

    name: str = "none"
    track_scale: tuple[float, float] | None = None
    width_scale: tuple[float, float] | None = None
    friction: tuple[float, float] | None = None
    sensor_noise: tuple[float, float] | None = None
    sensor_dropout: tuple[float, float] | None = None
    action_delay: tuple[int, int] | None = None
    obstacles: tuple[int, int] | None = None
    obstacle_size: tuple[float, float] = (0.5, 1.5)
    traffic: tuple[int, int] | None = None
    traffic_speed: tuple[float, float] | None = None
    traffic_behaviour: tuple[tuple[str, float], ...] | None = None
    stopped_in_lane: tuple[float, float] | None = None
    obstacle_centred: tuple[float, float] | None = None
    obstacle_cluster: tuple[float, float] | None = None
    obstacle_slalom: tuple[float, float] | None = None

    @classmethod
    def parse(cls, value: Any) -> "Randomization":
        """From ``"none"``, ``"mild"``, ``"full"``, a table of ranges, or a ``Randomization``;
        raises :class:`~drivesim.config.EnvConfigError` naming the key (``randomize.friction``)
        for anything else."""
        if isinstance(value, Randomization):
            return value
        if value is None:
            value = "none"
        if isinstance(value, str):
            if value not in PRESETS:
                raise EnvConfigError("randomize", value, f"must be one of {', '.join(map(repr, PRESETS))} or a "
                                     "table of ranges")
            return cls._from_table(value, PRESETS[value])
        if not isinstance(value, Mapping):
            raise EnvConfigError("randomize", value, f"must be 'none', 'mild', 'full' or a table of ranges, not "
                                 f"{type(value).__name__}")
        known = {f.name for f in fields(cls)} - {"name"}
        for key in value:
            if key != "base" and key not in known:
                raise _error(key, value[key], f"unknown key (valid: base, {', '.join(sorted(known))})")
        table = dict(value)
        base = table.pop("base", "none")
        if not isinstance(base, str) or base not in PRESETS:
            raise _error("base", base, f"must be one of {', '.join(map(repr, PRESETS))}")
        return cls._from_table("custom", {**PRESETS[base], **table})

    @classmethod
    def _from_table(cls, name: str, table: Mapping[str, Any]) -> "Randomization":
        parsed: dict[str, Any] = {}
        for key, value in table.items():
            parsed[key] = _parse_mix(value) if key == "traffic_behaviour" else _parse_range(key, value)
        return cls(name=name, **parsed)

    @property
    def active(self) -> bool:
        """Whether anything is drawn at all (``"none"`` draws nothing; keys that only shape other draws don't count)."""
        return any(getattr(self, f.name) is not None for f in fields(self)
                   if f.name not in ("name", "obstacle_size", "stopped_in_lane", "obstacle_centred", "obstacle_cluster",
                                     "obstacle_slalom"))

    def overridden_settings(self) -> set[str]:
        """The env keywords whose value this randomisation replaces at every reset."""
        return {OVERRIDES[f.name] for f in fields(self) if f.name in OVERRIDES and getattr(self, f.name) is not None}

    def to_table(self) -> dict[str, Any]:
        """A table that :meth:`parse` turns back into this randomisation (for configs and reports)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "name" or v is None:
                continue
            out[f.name] = dict(v) if f.name == "traffic_behaviour" else list(v)
        return out

    # -- drawing -------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator, track: Track, traffic: bool = True) -> "WorldDraw":
        """Every randomised value for one episode on ``track``, from ``rng`` in a fixed order
        (traffic last, so that drawing it or not leaves the other draws as they are);
        ``traffic=False``: an env without traffic cars, which draws none."""
        out = WorldDraw(track=track)
        if self.track_scale is not None:  # first: the presets, which do not scale, keep their draws
            out.track = scaled(track, float(rng.uniform(*self.track_scale)))
        if self.width_scale is not None:
            share = float(rng.uniform(*self.width_scale))
            out.track = narrowed(out.track, share, PASSING_LANE) if share < 1.0 else widened(out.track, share)
        if self.friction is not None:
            out.friction = float(rng.uniform(*self.friction))
        if self.sensor_noise is not None:
            out.sensor_noise = float(rng.uniform(*self.sensor_noise))
        if self.sensor_dropout is not None:
            out.sensor_dropout = float(rng.uniform(*self.sensor_dropout))
        if self.action_delay is not None:
            out.action_delay = int(rng.integers(self.action_delay[0], self.action_delay[1] + 1))
        traffic = traffic and self.traffic is not None
        # the traffic model does not steer round boxes: an episode has obstacles or traffic
        hazard = ("traffic" if rng.random() < 0.5 else "obstacles") if traffic and self.obstacles is not None else None
        if self.obstacles is not None and hazard != "traffic":
            count = int(rng.integers(self.obstacles[0], self.obstacles[1] + 1))
            # drawn only when the key is given, so that every other table's draws are unchanged
            cluster = self.obstacle_cluster is not None and bool(rng.random() < rng.uniform(*self.obstacle_cluster))
            slalom = self.obstacle_slalom is not None and bool(rng.random() < rng.uniform(*self.obstacle_slalom))
            if slalom:  # its own count: a slalom of one or two boxes is none
                count = int(rng.integers(SLALOM_BOXES[0], SLALOM_BOXES[1] + 1))
            out.obstacles = _place_obstacles(rng, out.track, count, self.obstacle_size, self.obstacle_centred,
                                             cluster or slalom, alternate=slalom)
        if traffic:
            out.traffic = [] if hazard == "obstacles" else self._draw_traffic(rng, out.track, [])
        return out

    def _draw_traffic(self, rng: np.random.Generator, track: Track, taken: list[float]) -> list[dict[str, Any]]:
        count = int(rng.integers(self.traffic[0], self.traffic[1] + 1))
        speed = self.traffic_speed or (10.0, 15.0)
        mix = self.traffic_behaviour or (("calm", 1.0),)
        names = [m[0] for m in mix]
        weights = np.array([m[1] for m in mix]) / sum(m[1] for m in mix)
        room = max(0.0, track.half_width - 2.5) / 2  # lateral offsets stay in the middle half of the road
        cars = []
        for s in _spread(rng, track, count, taken):
            car = {"s": round(s, 3), "offset": round(float(rng.uniform(-room, room)), 3)}
            cruise = round(float(rng.uniform(*speed)), 3)
            car["behaviour"] = names[int(rng.choice(len(names), p=weights))]
            if car["behaviour"] == "stopped":  # broken down, its preset's speed 0: on the shoulder or in the road
                car["offset"] = _millimetres_within(self._stopped_offset(rng, track, car["offset"]), max_offset(track))
            else:
                car["desired_speed"] = cruise
            cars.append(car)
        return cars

    def _stopped_offset(self, rng: np.random.Generator, track: Track, drawn: float) -> float:
        """Where a stopped car stands across the road, on the side of its ``drawn`` offset: on the
        shoulder, or (``stopped_in_lane``, and only then drawing) in the road like a box, with
        :data:`PASSING_LANE` free on its other side."""
        shoulder = math.copysign(max(0.0, track.half_width - 1.25), drawn)
        if self.stopped_in_lane is None or rng.random() >= rng.uniform(*self.stopped_in_lane):
            return shoulder
        lo = max(0.0, PASSING_LANE + CAR_WIDTH / 2 - track.half_width)
        hi = max_offset(track)  # as far out as the traffic model lets a car stand
        return shoulder if lo > hi else math.copysign(float(rng.uniform(lo, hi)), drawn)


def _millimetres_within(value: float, limit: float) -> float:
    """``value`` rounded to the millimetre, as the drawn tables are written, but never past ``limit``
    either side: a draw just inside the traffic model's limit must not round to just outside it
    (2.3517 m to 2.352 m on a 7.10 m road), where the table would be refused mid-run."""
    rounded = round(value, 3)
    if abs(rounded) <= limit:
        return rounded
    return math.copysign(math.floor(limit * 1000) / 1000, value)


@dataclass
class WorldDraw:
    """What one reset drew: the (possibly narrowed) track and the values that replace the env's
    settings for the episode (``None``: not randomised, the setting stands)."""

    track: Track
    friction: float | None = None
    sensor_noise: float | None = None
    sensor_dropout: float | None = None
    action_delay: int | None = None
    obstacles: list[dict[str, float]] = field(default_factory=list)
    traffic: list[dict[str, Any]] | None = None

    def obstacle_objects(self) -> list[Obstacle]:
        out = []
        for o in self.obstacles:
            x, y, h = self.track.point_at(o["s"], o["offset"])
            out.append(Obstacle(x, y, o["length"], o["width"], h))
        return out

    def report(self, spec: Randomization, original_width: float) -> dict[str, Any]:
        """``info["randomization"]``: the drawn values, only for the keys ``spec`` randomises."""
        out: dict[str, Any] = {"preset": spec.name}
        if spec.track_scale is not None:
            out["length"] = self.track.length
        if spec.width_scale is not None:
            out["width"] = self.track.width
            out["width_scale"] = self.track.width / original_width
        for key in ("friction", "sensor_noise", "sensor_dropout", "action_delay"):
            if getattr(spec, key) is not None:
                out[key] = getattr(self, key)
        if spec.obstacles is not None:
            out["obstacles"] = [dict(o) for o in self.obstacles]
        if self.traffic is not None:
            out["traffic"] = [dict(c) for c in (self.traffic or [])]
        return out


# -- placing boxes and cars ------------------------------------------------------------------
def _start_s(track: Track) -> float:
    x, y, _ = track.start_pose
    return track.project(x, y)[1]


def _spread(rng: np.random.Generator, track: Track, count: int, taken: list[float]) -> list[float]:
    """``count`` arc positions spread around ``track``, one per equal slot of the stretch that
    keeps clear of the start, jittered inside it so that they stay :data:`MIN_SPACING` apart;
    a position within ``MIN_SPACING / 2`` of one in ``taken`` (an obstacle) moves on past it,
    or is dropped when that leaves the stretch. Fewer when the track is too short for them."""
    if count <= 0:
        return []
    L = track.length
    free = L - START_CLEAR_AHEAD - START_CLEAR_BEHIND
    count = min(count, int(free // MIN_SPACING))
    if count <= 0:
        return []
    slot = free / count
    ahead = [START_CLEAR_AHEAD + i * slot + MIN_SPACING / 2 + float(rng.uniform(0.0, slot - MIN_SPACING))
             for i in range(count)]
    return _clear_of(track, ahead, taken)


def _clustered(rng: np.random.Generator, track: Track, count: int, taken: list[float]) -> list[float]:
    """``obstacle_cluster``: ``count`` arc positions in one stretch of the lap that keeps clear of
    the start, each :data:`MIN_SPACING` to 1.5 times that past the last (as many as fit)."""
    if count <= 0:
        return []
    free = track.length - START_CLEAR_AHEAD - START_CLEAR_BEHIND
    if free < 0.0:  # a track shorter than the start's clear stretch: no room, as in _spread
        return []
    gaps = np.cumsum(np.concatenate([[0.0], rng.uniform(MIN_SPACING, 1.5 * MIN_SPACING, count - 1)]))
    gaps = gaps[gaps <= free]
    first = START_CLEAR_AHEAD + float(rng.uniform(0.0, free - gaps[-1]))
    return _clear_of(track, [first + float(g) for g in gaps], taken)


def _clear_of(track: Track, ahead: list[float], taken: list[float]) -> list[float]:
    """Arc positions from distances ``ahead`` of the start: one within ``MIN_SPACING / 2`` of one in
    ``taken`` moves on past it, and is dropped when that leaves the stretch clear of the start."""
    L = track.length
    s0 = _start_s(track)
    busy = sorted((t - s0) % L for t in taken)  # measured from the start, like r below
    out = []
    for r in ahead:
        for t in busy:
            if abs(r - t) < MIN_SPACING / 2:
                r = t + MIN_SPACING / 2
        if r <= L - START_CLEAR_BEHIND:
            out.append((s0 + r) % L)
    return out


def _place_obstacles(rng: np.random.Generator, track: Track, count: int, size: tuple[float, float],
                     centred: tuple[float, float] | None = None, cluster: bool = False,
                     alternate: bool = False) -> list[dict]:
    """``count`` boxes, each on one side of the road with :data:`PASSING_LANE` free beside it
    (a box is at most ``width - PASSING_LANE`` across), clear of the track's own obstacles.
    ``centred`` (``obstacle_centred``; only then drawing): the chance that a box stands astride the
    centreline instead, lane kept, where a driver must choose a side (uniformly, 4.5 % of boxes do).
    ``cluster``: in one stretch (:func:`_clustered`), not spread round the lap. ``alternate``
    (``obstacle_slalom``): each box on the other side of the road from the last, none astride."""
    hw = track.half_width
    own = [track.project(ob.x, ob.y)[1] for ob in track.obstacles]
    out = []
    side = 1.0 if alternate and rng.random() < 0.5 else -1.0  # a slalom's first side; its boxes alternate
    for s in (_clustered if cluster else _spread)(rng, track, count, own):
        length = float(rng.uniform(*size))
        width = min(float(rng.uniform(*size)), max(0.0, track.width - PASSING_LANE))
        side = -side if alternate else (1.0 if rng.random() < 0.5 else -1.0)
        lo = max(0.0, PASSING_LANE + width / 2 - hw)
        hi = hw - width / 2
        off = float(rng.uniform(lo, hi)) if hi > lo else lo
        if centred is not None and not alternate and rng.random() < rng.uniform(*centred) and lo <= width / 2 <= hi:
            off = float(rng.uniform(lo, width / 2))  # the box covers the centreline (touches it at lo = width / 2)
        if width <= 0.05 or lo > hi:
            continue  # too narrow a road for a box and a lane beside it
        out.append({"s": round(s, 3), "offset": round(side * off, 3), "length": round(length, 3),
                    "width": round(width, 3)})
    return out
