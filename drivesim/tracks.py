"""Tracks: a closed centreline (metres) with a width, optional box obstacles and a start pose.

A track file is TOML::

    name = "oval"                      # str, required
    description = "An easy oval."      # str, optional
    width = 14.0                       # metres between the two walls, required, 0 < width <= 100
    centerline = [[0.0, 0.0], [50.0, 0.0], ...]   # closed polyline in metres, required: at most
                                       # 10,000 points, 25 km around, |x| and |y| <= 100 km
    smooth = true                      # optional (default true): a centripetal Catmull-Rom
                                       # spline through the points, resampled every ~2 m;
                                       # false: straight segments between the points, which
                                       # must then be dense enough to bend gently

    [start]                            # optional; default: the first point, facing the second
    x = 0.0
    y = 0.0
    heading = 0.0                      # degrees, counter-clockwise from +x

    [[obstacles]]                      # optional, any number of boxes
    x = 100.0                          # either x, y (world metres) ...
    y = 3.0
    # s = 120.0                        # ... or s (metres along the centreline from its first
    # offset = -2.0                    #     point) and offset (metres, left of the centreline)
    length = 2.0                       # metres, > 0
    width = 1.0                        # metres, > 0
    angle = 0.0                        # degrees (world frame with x, y; track frame with s)
                                       # a box must stand on the track and leave 2 m beside it

    [[traffic]]                        # optional: traffic cars (see drivesim.traffic), or
    s = 150.0                          # `traffic = 4` for four cars spread round the track
    offset = 0.0
    speed = 10.0
    behaviour = "calm"                 # a preset; any behaviour parameter may follow

The file is UTF-8 (as TOML requires). The centreline is closed: the last point joins the
first (repeating the first point at the end is allowed). A file that is not valid raises :class:`TrackError`, whose message names
the file, the field and the problem, e.g. ``oval.toml: centerline: self-intersecting
(segments 3 and 17 cross)``.

Everything is in SI units: metres, and degrees only in files (radians in code).

Why this module is long: a track's schema, its checks and the errors that name a file's field
are one job (what makes a valid track), and splitting them would scatter the schema; the pure
polyline geometry they use lives in :mod:`drivesim.polyline`.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .polyline import catmull_rom_closed, crossing_pairs, densify, smoothed_curvature, vertex_curvature

__all__ = [
    "Track",
    "Obstacle",
    "TrackError",
    "load_track",
    "list_tracks",
    "generate_track",
    "generate_fast_track",
    "FAST_MIN_RADIUS",
    "generator",
    "split_generated",
    "GENERATORS",
    "parse_obstacles",
    "parse_start",
    "check_edges",
    "check_start",
    "TRACK_DIR",
]

TRACK_DIR = Path(__file__).with_name("track_files")
#: spacing of the resampled centreline, metres
SAMPLE_SPACING = 2.0
#: smallest radius of curvature a centreline may have, whatever its width, metres
MIN_RADIUS = 5.0
#: the largest track: centreline length (m), control points, coordinates (|x|, |y|, m), width (m).
#: 25 km is ten times the longest built-in track and builds in well under a second; beyond it
#: the 2 m resampling and the wall shapes would take minutes and gigabytes
MAX_LENGTH = 25_000.0
MAX_POINTS = 10_000
MAX_COORDINATE = 100_000.0
MAX_WIDTH = 100.0
#: an obstacle must leave this much free width beside it (the car is 1.8 m wide), metres
MIN_GAP = 2.0

_TOP_LEVEL_KEYS = {"name", "description", "width", "centerline", "smooth", "start", "obstacles", "traffic"}
_OBSTACLE_KEYS = {"x", "y", "s", "offset", "length", "width", "angle"}
_START_KEYS = {"x", "y", "heading"}


class TrackError(ValueError):
    """A track file or track definition that is not valid (names the file, field and problem)."""


@dataclass(frozen=True)
class Obstacle:
    """A static box obstacle: centre ``(x, y)`` in metres, ``length`` along ``angle`` (radians),
    ``width`` across it."""

    x: float
    y: float
    length: float
    width: float
    angle: float = 0.0

    def corners(self) -> np.ndarray:
        """The 4 corners, counter-clockwise, as a (4, 2) array."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([self.x, self.y])


@dataclass(eq=False)
class Track:
    """A closed track. Build with :func:`load_track`, :func:`generate_track` or
    :meth:`Track.from_points` (all validate).

    ``centerline`` is the resampled closed polyline the simulator uses, shape (n, 2), without
    a repeated last point; segment ``i`` runs from point ``i`` to point ``(i + 1) % n``.
    """

    name: str
    width: float
    centerline: np.ndarray
    control_points: np.ndarray
    obstacles: tuple[Obstacle, ...] = ()
    start: tuple[float, float, float] | None = None  # x, y, heading (radians)
    description: str = ""
    source: str = ""
    traffic: Any = ()  # the track file's traffic: an int or a tuple of tables (drivesim.traffic)
    # derived (filled by __post_init__)
    seg_len: np.ndarray = field(init=False, repr=False)
    cum_s: np.ndarray = field(init=False, repr=False)
    tangents: np.ndarray = field(init=False, repr=False)
    normals: np.ndarray = field(init=False, repr=False)
    headings: np.ndarray = field(init=False, repr=False)
    curvature: np.ndarray = field(init=False, repr=False)
    length: float = field(init=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.centerline, dtype=np.float64)
        self.centerline = pts
        d = np.roll(pts, -1, axis=0) - pts
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.tangents = d / self.seg_len[:, None]
        self.normals = np.stack([-self.tangents[:, 1], self.tangents[:, 0]], axis=1)  # left
        self.headings = np.arctan2(self.tangents[:, 1], self.tangents[:, 0])
        self.cum_s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum_s[-1])
        self.curvature = vertex_curvature(pts)

    # -- geometry helpers -------------------------------------------------------------
    @property
    def half_width(self) -> float:
        return self.width / 2

    def edges(self, offset: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Left and right edges (n, 2) at ``offset`` from the centreline (default half width),
        with mitred vertices."""
        off = self.half_width if offset is None else offset
        n_prev = np.roll(self.normals, 1, axis=0)
        miter = self.normals + n_prev
        miter /= np.linalg.norm(miter, axis=1)[:, None]
        cos_half = np.clip(np.sum(miter * self.normals, axis=1), 0.3, 1.0)
        vec = miter * (off / cos_half)[:, None]
        return self.centerline + vec, self.centerline - vec

    def point_at(self, s: float, offset: float = 0.0) -> tuple[float, float, float]:
        """World ``(x, y, heading)`` at arc length ``s`` (wrapped) and lateral ``offset``
        (metres, left positive) from the centreline."""
        s = s % self.length
        i = int(np.searchsorted(self.cum_s, s, side="right") - 1)
        i = min(max(i, 0), len(self.seg_len) - 1)
        t = s - self.cum_s[i]
        p = self.centerline[i] + self.tangents[i] * t + self.normals[i] * offset
        return float(p[0]), float(p[1]), float(self.headings[i])

    def project(self, x: float, y: float) -> tuple[int, float, float]:
        """Full search: ``(segment index, s, signed lateral offset)`` of the nearest centreline
        point to ``(x, y)``."""
        p = np.array([x, y]) - self.centerline
        t = np.clip(np.sum(p * self.tangents, axis=1), 0.0, self.seg_len)
        foot = self.centerline + self.tangents * t[:, None]
        dist = np.hypot(x - foot[:, 0], y - foot[:, 1])
        i = int(np.argmin(dist))
        lat = float(np.dot(p[i], self.normals[i]))
        return i, float(self.cum_s[i] + t[i]), lat

    @property
    def start_pose(self) -> tuple[float, float, float]:
        """The start pose ``(x, y, heading)``: the file's ``start`` or the first point."""
        if self.start is not None:
            return self.start
        return float(self.centerline[0, 0]), float(self.centerline[0, 1]), float(self.headings[0])

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the track's outer edges plus ``margin``."""
        left, right = self.edges()
        allp = np.concatenate([left, right])
        lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def with_width(self, width: float) -> "Track":
        """A copy ``width`` metres wide about the same centreline, everything else kept (its
        obstacles, start and traffic too)."""
        return replace(self, width=width)

    def with_obstacles(self, obstacles: Iterable[Obstacle]) -> "Track":
        """A copy with extra obstacles added."""
        return replace(self, obstacles=tuple(self.obstacles) + tuple(obstacles))

    # -- construction -----------------------------------------------------------------
    @classmethod
    def from_points(
        cls,
        name: str,
        width: float,
        points: Sequence[Sequence[float]],
        *,
        obstacles: Iterable[Obstacle | Mapping[str, Any]] = (),
        start: Sequence[float] | Mapping[str, float] | None = None,
        smooth: bool = True,
        description: str = "",
        source: str | None = None,
        min_radius: float | None = None,
        traffic: Any = None,
    ) -> "Track":
        """Build and validate a track from centreline control points (metres).

        ``start`` is ``(x, y, heading_degrees)`` or a mapping with those keys. Raises
        :class:`TrackError` naming ``source`` (default: ``name``), the field and the problem.
        """
        src = source or name
        raw = _check_points(src, points)
        width = _check_number(src, "width", width, positive=True)
        if width > MAX_WIDTH:
            raise _err(src, "width", f"{width:g} m is wider than the largest track width, {MAX_WIDTH:g} m")
        _check_polyline_simple(src, raw)
        pts = catmull_rom_closed(raw, SAMPLE_SPACING) if smooth else densify(raw, SAMPLE_SPACING)
        _check_curvature(src, pts, raw, width, min_radius)
        track = cls(str(name), float(width), pts, raw, (), None, description, src)
        check_edges(src, track)
        track.obstacles = tuple(parse_obstacles(obstacles, track, src))
        if start is not None:
            track.start = parse_start(src, start)
        check_start(src, track)
        if traffic:
            from .traffic import TrafficError, parse_traffic

            if not isinstance(traffic, (int, list, tuple)) or isinstance(traffic, bool):
                raise _err(src, "traffic", f"must be a number of cars or a list of tables, got {traffic!r}")
            try:
                parse_traffic(traffic, track, src)
            except TrafficError as err:
                raise TrackError(str(err)) from None
            track.traffic = traffic if isinstance(traffic, int) else tuple(traffic)
        return track


# ----------------------------------------------------------------------------------------
# validation helpers


def _err(src: str, fld: str, problem: str) -> TrackError:
    return TrackError(f"{src}: {fld}: {problem}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)


def _check_number(src: str, fld: str, v: Any, positive: bool = False) -> float:
    if not _is_number(v):
        raise _err(src, fld, f"must be a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _err(src, fld, f"must be finite, got {v}")
    if positive and v <= 0:
        raise _err(src, fld, f"must be positive, got {v:g}")
    return v


def _check_points(src: str, points: Any) -> np.ndarray:
    if isinstance(points, np.ndarray):
        points = points.tolist()
    if not isinstance(points, (list, tuple)):
        raise _err(src, "centerline", f"must be a list of [x, y] points, got {type(points).__name__}")
    if len(points) > MAX_POINTS:
        raise _err(src, "centerline", f"too many points: {len(points):,} (at most {MAX_POINTS:,})")
    out = []
    for i, p in enumerate(points):
        if not isinstance(p, (list, tuple)) or len(p) != 2 or not all(_is_number(c) for c in p):
            raise _err(src, "centerline", f"point {i} must be [x, y] with two numbers, got {p!r}")
        if not all(math.isfinite(float(c)) for c in p):
            raise _err(src, "centerline", f"point {i} is not finite: {p!r}")
        if not all(abs(float(c)) <= MAX_COORDINATE for c in p):
            raise _err(src, "centerline", f"point {i} {p!r} is more than {MAX_COORDINATE:,.0f} m from the origin "
                       "on an axis (coordinates are metres)")
        out.append((float(p[0]), float(p[1])))
    if len(out) >= 2 and out[0] == out[-1]:
        out = out[:-1]
    if len(out) < 4:
        raise _err(src, "centerline", f"too few points: {len(out)} (a closed track needs at least 4)")
    arr = np.array(out)
    d = np.hypot(*(np.roll(arr, -1, axis=0) - arr).T)
    if np.any(d < 1e-6):
        i = int(np.argmax(d < 1e-6))
        raise _err(src, "centerline", f"points {i} and {(i + 1) % len(arr)} coincide")
    if d.sum() > MAX_LENGTH:
        raise _err(src, "centerline", f"too long: {d.sum() / 1000:,.1f} km around (at most {MAX_LENGTH / 1000:g} km; "
                   "coordinates are metres)")
    return arr


def _check_polyline_simple(src: str, pts: np.ndarray) -> None:
    p1 = np.roll(pts, -1, axis=0)
    pairs = crossing_pairs(pts, p1, adjacent=1)
    if pairs:
        i, j = pairs[0]
        raise _err(src, "centerline", f"self-intersecting (segments {i} and {j} cross)")


def _nearest_control(raw: np.ndarray, p: np.ndarray) -> int:
    return int(np.argmin(np.hypot(*(raw - p).T)))


def _radius_needed(width: float, min_radius: float | None) -> float:
    """The smallest radius of curvature a centreline of ``width`` may have (see _check_curvature)."""
    return max(width / 2, MIN_RADIUS if min_radius is None else min_radius)


def _check_curvature(src: str, pts: np.ndarray, raw: np.ndarray, width: float, min_radius: float | None) -> None:
    k3 = smoothed_curvature(pts, absolute=True)  # a single kink judged by its neighbourhood
    i = int(np.argmax(k3))
    radius = 1.0 / max(k3[i], 1e-12)
    need = _radius_needed(width, min_radius)
    if radius < need:
        j = _nearest_control(raw, pts[i])
        what = "half the width" if need == width / 2 else "the minimum radius"
        raise _err(src, "centerline", f"too tightly curved for its width {width:g} m: radius {radius:.1f} m "
                   f"near point {j} ({raw[j, 0]:g}, {raw[j, 1]:g}) is less than {what} ({need:g} m)")
    # total turning must be +-360 degrees for a simple closed curve
    d = np.roll(pts, -1, axis=0) - pts
    a = np.arctan2(d[:, 1], d[:, 0])
    total = np.sum((np.roll(a, -1) - a + np.pi) % (2 * np.pi) - np.pi)
    if abs(abs(total) - 2 * np.pi) > 0.1:
        raise _err(src, "centerline", f"self-intersecting (it turns {math.degrees(total):.0f} degrees in all, not 360)")


def check_edges(src: str, track: Track) -> None:
    """Raise :class:`TrackError` where the track's walls cross (two stretches closer than its width, or a
    bend too tight for it)."""
    left, right = track.edges(track.half_width + 0.25)
    n = len(left)
    p0 = np.concatenate([left, right])
    p1 = np.concatenate([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
    ring = np.repeat([0, 1], n)
    pairs = crossing_pairs(p0, p1, adjacent=2, closed_n=n, ring_ids=ring)
    if pairs:
        i, j = pairs[0]
        a = _nearest_control(track.control_points, track.centerline[i % n])
        b = _nearest_control(track.control_points, track.centerline[j % n])
        raise _err(src, "centerline", f"the track's edges cross near points {min(a, b)} and {max(a, b)} "
                   f"(two parts of the track are closer than its width {track.width:g} m, or a bend is too tight)")


def parse_start(src: str, start: Any) -> tuple[float, float, float]:
    """``(x, y, heading radians)`` from ``{x, y, heading}`` or ``[x, y, heading_degrees]``."""
    if isinstance(start, Mapping):
        unknown = set(start) - _START_KEYS
        if unknown:
            raise _err(src, "start", f"unknown key {sorted(unknown)[0]!r} (expected x, y, heading)")
        missing = [k for k in ("x", "y") if k not in start]
        if missing:
            raise _err(src, "start", f"missing {missing[0]!r}")
        x = _check_number(src, "start.x", start["x"])
        y = _check_number(src, "start.y", start["y"])
        h = _check_number(src, "start.heading", start.get("heading", 0.0))
    elif isinstance(start, (list, tuple, np.ndarray)) and len(start) == 3:
        x = _check_number(src, "start[0] (x)", start[0])
        y = _check_number(src, "start[1] (y)", start[1])
        h = _check_number(src, "start[2] (heading)", start[2])
    else:
        raise _err(src, "start", f"must be a table {{x, y, heading}} or [x, y, heading_degrees], got {start!r}")
    return x, y, math.radians(h)


def check_start(src: str, track: Track, fld: str = "start") -> None:
    """The start pose must lie on the track, clear of the walls and of every obstacle."""
    x, y, _ = track.start_pose
    _, _, lat = track.project(x, y)
    room = track.half_width - 1.0  # the car is 1.8 m wide
    if abs(lat) > room:
        raise _err(src, fld, f"({x:g}, {y:g}) is {abs(lat):.1f} m from the centreline: the car does not fit "
                   f"there (at most {max(room, 0):.1f} m on a {track.width:g} m-wide track)")
    for i, ob in enumerate(track.obstacles):
        reach = math.hypot(ob.length, ob.width) / 2 + 2.25 + 0.5  # obstacle and car half-diagonals
        if math.hypot(ob.x - x, ob.y - y) < reach:
            raise _err(src, f"obstacles[{i}]", f"overlaps the start pose ({x:g}, {y:g})")


def parse_obstacles(obstacles: Any, track: Track, src: str = "obstacles") -> list[Obstacle]:
    """Parse obstacles (``Obstacle`` objects or mappings in the track-file format) for ``track``."""
    if obstacles is None:
        return []
    if isinstance(obstacles, (Mapping, Obstacle)):
        obstacles = [obstacles]
    if not isinstance(obstacles, (list, tuple)):
        raise _err(src, "obstacles", f"must be a list of tables, got {type(obstacles).__name__}")
    out = []
    for i, ob in enumerate(obstacles):
        fld = f"obstacles[{i}]"
        if isinstance(ob, Obstacle):
            _check_obstacle_fits(src, fld, ob, track)
            out.append(ob)
            continue
        if not isinstance(ob, Mapping):
            raise _err(src, fld, f"must be a table with x, y (or s, offset), length, width, angle; got {ob!r}")
        unknown = set(ob) - _OBSTACLE_KEYS
        if unknown:
            raise _err(src, fld, f"unknown key {sorted(unknown)[0]!r} (expected x, y or s, offset; length, width, angle)")
        for k in ("length", "width"):
            if k not in ob:
                raise _err(src, fld, f"missing {k!r}")
        length = _check_number(src, f"{fld}.length", ob["length"], positive=True)
        wid = _check_number(src, f"{fld}.width", ob["width"], positive=True)
        ang = math.radians(_check_number(src, f"{fld}.angle", ob.get("angle", 0.0)))
        if "s" in ob:
            if "x" in ob or "y" in ob:
                raise _err(src, fld, "give either x, y or s, offset, not both")
            s = _check_number(src, f"{fld}.s", ob["s"])
            off = _check_number(src, f"{fld}.offset", ob.get("offset", 0.0))
            x, y, h = track.point_at(s, off)
            ang += h
        else:
            for k in ("x", "y"):
                if k not in ob:
                    raise _err(src, fld, f"missing {k!r} (or give s and offset)")
            x = _check_number(src, f"{fld}.x", ob["x"])
            y = _check_number(src, f"{fld}.y", ob["y"])
        ob = Obstacle(x, y, length, wid, ang)
        _check_obstacle_fits(src, fld, ob, track)
        out.append(ob)
    return out


def _check_obstacle_fits(src: str, fld: str, ob: Obstacle, track: Track) -> None:
    """An obstacle must stand (at least partly) on the track and leave room to pass it."""
    i, _, _ = track.project(ob.x, ob.y)
    lateral = (ob.corners() - track.centerline[i]) @ track.normals[i]  # corners' offsets, left positive
    lo, hi = float(lateral.min()), float(lateral.max())
    hw = track.half_width
    if lo >= hw or hi <= -hw:
        beyond = lo - hw if lo >= hw else -hw - hi
        raise _err(src, fld, f"off the track: the whole box is {beyond:.1f} m beyond the track's "
                   f"{'left' if lo >= hw else 'right'} edge (at ({ob.x:g}, {ob.y:g}))")
    gap = max(hw - hi, lo + hw)
    if gap < MIN_GAP:
        raise _err(src, fld, f"blocks the track: it leaves {max(gap, 0.0):.1f} m free beside it on the {track.width:g} m-"
                   f"wide track at ({ob.x:g}, {ob.y:g}); the car needs {MIN_GAP:g} m")


# ----------------------------------------------------------------------------------------
# loading


def list_tracks() -> list[str]:
    """Names of the built-in tracks (files in ``drivesim/track_files``)."""
    return sorted(p.stem for p in TRACK_DIR.glob("*.toml"))


def load_track(name_or_path: "str | os.PathLike[str] | Track") -> Track:
    """Load a built-in track by name, a track file by path, or a generated one: ``"random:SEED"``
    (:func:`generate_track`) or ``"switchback:SEED"`` (:mod:`drivesim.switchback`).

    Raises :class:`TrackError` for an unknown name, a missing file or an invalid file.
    """
    if isinstance(name_or_path, Track):
        return name_or_path
    spec = os.fspath(name_or_path)
    generated = split_generated(spec)
    if generated is not None:
        kind, seed_text = generated
        try:
            seed = int(seed_text)
        except ValueError:
            raise TrackError(f"{spec}: track: the seed after '{kind}:' must be an integer, got {seed_text!r}") from None
        return generator(kind)(seed)
    path = Path(spec)
    if path.suffix != ".toml" and os.sep not in spec and "/" not in spec:
        builtin = TRACK_DIR / f"{spec}.toml"
        if builtin.exists():
            return _load_file_cached(str(builtin))
        raise TrackError(f"{spec}: track: unknown built-in track (built-in: {', '.join(list_tracks())}; "
                         "or give a path to a .toml file, or random:SEED)")
    if not path.exists():
        if not path.is_absolute() and (TRACK_DIR / path).exists():  # "oval.toml": the built-in file
            return _load_file_cached(str(TRACK_DIR / path))
        raise TrackError(f"{spec}: track: no such file")
    return _load_file_cached(str(path.resolve()), path.stat().st_mtime_ns)


@lru_cache(maxsize=64)
def _load_file_cached(path: str, mtime: int = 0) -> Track:
    return _load_file(Path(path))


def _load_file(path: Path) -> Track:
    src = path.name
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except UnicodeDecodeError as e:
        raise TrackError(f"{src}: (file): not UTF-8 text ({e.reason} at byte {e.start}); a track file is TOML, "
                         "which is UTF-8") from None
    except tomllib.TOMLDecodeError as e:
        raise TrackError(f"{src}: (file): not valid TOML: {e}") from None
    except OSError as e:
        raise TrackError(f"{src}: (file): cannot read: {e}") from None
    unknown = sorted(set(data) - _TOP_LEVEL_KEYS)
    if unknown:
        raise _err(src, unknown[0], f"unknown field (expected one of {', '.join(sorted(_TOP_LEVEL_KEYS))})")
    for key in ("name", "width", "centerline"):
        if key not in data:
            raise _err(src, key, "missing (required)")
    if not isinstance(data["name"], str) or not data["name"]:
        raise _err(src, "name", f"must be a non-empty string, got {data['name']!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, "description", f"must be a string, got {desc!r}")
    smooth = data.get("smooth", True)
    if not isinstance(smooth, bool):
        raise _err(src, "smooth", f"must be true or false, got {smooth!r}")
    return Track.from_points(data["name"], data["width"], data["centerline"], obstacles=data.get("obstacles", ()),
                             start=data.get("start"), smooth=smooth, description=desc, source=src,
                             traffic=data.get("traffic"))


# ----------------------------------------------------------------------------------------
# generators

#: the track generators by name: ``"NAME:SEED"`` loads one, and ``RandomTrack-v0``'s
#: ``track_generator`` draws from them
GENERATORS = ("random", "switchback", "fast")


def generator(kind: str):
    """The function ``seed -> Track`` of the generator named ``kind`` (one of :data:`GENERATORS`)."""
    if kind == "random":
        return generate_track
    if kind == "switchback":
        from .switchback import generate_switchback_track  # it builds on this module

        return generate_switchback_track
    if kind == "fast":
        return generate_fast_track
    raise ValueError(f"unknown track generator {kind!r} (known: {', '.join(GENERATORS)})")


def split_generated(spec: str) -> tuple[str, str] | None:
    """``(generator, seed text)`` of a generated track's name such as ``"switchback:12"``; ``None``
    for any other track name or path."""
    kind, sep, seed_text = spec.partition(":")
    return (kind, seed_text) if sep and kind in GENERATORS else None


@lru_cache(maxsize=256)
def generate_track(seed: int) -> Track:
    """A random closed track from ``seed`` (always valid; deterministic across processes).

    Star-shaped around the origin: 8 to 14 control points at jittered angles, radii between
    roughly 40 and 170 m, width 10 to 14 m, minimum radius of curvature 12 m (or the width),
    driven clockwise or anticlockwise, starting at any control point; invalid draws are
    redrawn from the same seeded generator.
    """
    seed = int(seed)
    return _star_track(np.random.default_rng(seed), f"random:{seed}", f"generated from seed {seed}",
                       points=(8, 15), base=(90.0, 170.0), spread=(0.35, 1.0),
                       min_radius=lambda width: max(12.0, width))


#: every bend of a generated fast circuit (:func:`generate_fast_track`) has at least this radius, metres
FAST_MIN_RADIUS = 60.0


@lru_cache(maxsize=256)
def generate_fast_track(seed: int) -> Track:
    """A random fast circuit from ``seed``, like the builtin ``flow``: long sweeping bends where
    a car runs at its top speed (the reference driver spends about half a lap above 32 m/s).
    Star-shaped as :func:`generate_track`'s tracks, but 3 times larger and rounder: 6 to 10
    control points, radii between roughly 140 and 450 m, about 1.1-2.4 km round, width 10 to 14 m,
    every bend 60 m of radius or more. ``"fast:SEED"`` names one."""
    seed = int(seed)
    return _star_track(np.random.default_rng([seed, 0xFA57]), f"fast:{seed}",  # its own stream
                       f"fast circuit from seed {seed}", points=(6, 11), base=(250.0, 450.0), spread=(0.55, 1.0),
                       min_radius=lambda width: FAST_MIN_RADIUS)


def _star_track(rng: np.random.Generator, name: str, description: str, points: tuple[int, int],
                base: tuple[float, float], spread: tuple[float, float], min_radius) -> Track:
    """A valid star-shaped track drawn from ``rng``: ``points`` (low, high) control points at jittered
    angles round the origin, at radii of ``spread`` times a ``base`` radius; redrawn until its
    bends keep ``min_radius(width)``, up to 200 times."""
    from ._track_kernels import curves_tighter_than  # numba: imported on first use

    def build(pts: np.ndarray, width: float) -> Track:
        return Track.from_points(name, width, pts, description=description, source=name,
                                 min_radius=min_radius(width))

    last: Exception | None = None
    for _ in range(200):
        k = int(rng.integers(*points))
        r0 = rng.uniform(*base)
        ang = 2 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k
        rad = r0 * rng.uniform(*spread, k)
        width = float(rng.uniform(10.0, 14.0))
        pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        pts = np.round(pts, 2)
        if rng.random() < 0.5:  # clockwise half of the time
            pts = pts[::-1]
        pts = np.roll(pts, -int(rng.integers(0, k)), axis=0)  # start anywhere
        # most draws curve too tightly: reject those without building them when the compiled
        # estimate of _check_curvature's measure is clearly past the limit (1e-9 relative: far
        # beyond its rounding), so that from_points decides every other draw, as it always did
        # (a closing point equal to the first, which from_points drops, is left to from_points)
        limit = 1.0 / _radius_needed(width, min_radius(width))
        closing = (pts[0] == pts[-1]).all()
        if not closing and curves_tighter_than(np.ascontiguousarray(pts), SAMPLE_SPACING, limit * (1.0 + 1e-9)):
            last = None
            continue
        try:
            return build(pts, width)
        except TrackError as e:
            last = e
    if last is None:  # the last draw was rejected unbuilt: its error, as from_points words it
        try:
            build(pts, width)
        except TrackError as e:
            last = e
    raise RuntimeError(f"{name}: no valid track after 200 draws ({last})")
