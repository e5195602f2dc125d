"""Tracks: a closed centreline (metres) with a width, optional box obstacles and a start pose.

A track file is TOML::

    name = "oval"                      # str, required
    description = "An easy oval."      # str, optional
    width = 14.0                       # metres between the two walls, required, > 0
    centerline = [[0.0, 0.0], [50.0, 0.0], ...]   # closed polyline in metres, required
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

The centreline is closed: the last point joins the first (repeating the first point at the
end is allowed). A file that is not valid raises :class:`TrackError`, whose message names
the file, the field and the problem, e.g. ``oval.toml: centerline: self-intersecting
(segments 3 and 17 cross)``.

Everything is in SI units: metres, and degrees only in files (radians in code).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = [
    "Track",
    "Obstacle",
    "TrackError",
    "load_track",
    "list_tracks",
    "generate_track",
    "parse_obstacles",
    "parse_start",
    "check_start",
    "TRACK_DIR",
]

TRACK_DIR = Path(__file__).with_name("track_files")
#: spacing of the resampled centreline, metres
SAMPLE_SPACING = 2.0
#: smallest radius of curvature a centreline may have, whatever its width, metres
MIN_RADIUS = 5.0

_TOP_LEVEL_KEYS = {"name", "description", "width", "centerline", "smooth", "start", "obstacles"}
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
        self.curvature = _vertex_curvature(pts)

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

    def with_obstacles(self, obstacles: Iterable[Obstacle]) -> "Track":
        """A copy with extra obstacles added."""
        t = Track(self.name, self.width, self.centerline, self.control_points,
                  tuple(self.obstacles) + tuple(obstacles), self.start, self.description, self.source)
        return t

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
    ) -> "Track":
        """Build and validate a track from centreline control points (metres).

        ``start`` is ``(x, y, heading_degrees)`` or a mapping with those keys. Raises
        :class:`TrackError` naming ``source`` (default: ``name``), the field and the problem.
        """
        src = source or name
        raw = _check_points(src, points)
        width = _check_number(src, "width", width, positive=True)
        _check_polyline_simple(src, raw)
        pts = _catmull_rom_closed(raw, SAMPLE_SPACING) if smooth else _densify(raw, SAMPLE_SPACING)
        _check_curvature(src, pts, raw, width, min_radius)
        track = cls(str(name), float(width), pts, raw, (), None, description, src)
        _check_edges(src, track)
        track.obstacles = tuple(parse_obstacles(obstacles, track, src))
        if start is not None:
            track.start = parse_start(src, start)
        check_start(src, track)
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
    out = []
    for i, p in enumerate(points):
        if not isinstance(p, (list, tuple)) or len(p) != 2 or not all(_is_number(c) for c in p):
            raise _err(src, "centerline", f"point {i} must be [x, y] with two numbers, got {p!r}")
        if not all(math.isfinite(float(c)) for c in p):
            raise _err(src, "centerline", f"point {i} is not finite: {p!r}")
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
    return arr


def _segments_cross(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Proper-or-touching intersection test, vectorised over broadcast arrays of shape (..., 2)."""

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    o1 = orient(a0, a1, b0)
    o2 = orient(a0, a1, b1)
    o3 = orient(b0, b1, a0)
    o4 = orient(b0, b1, a1)
    return (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~((o1 == 0) & (o2 == 0))


def _crossing_pairs(p0: np.ndarray, p1: np.ndarray, adjacent: int, closed_n: int | None = None,
                    ring_ids: np.ndarray | None = None, first_only: bool = True) -> list[tuple[int, int]]:
    """Index pairs (i < j), sorted, of segments p0[i]-p1[i] and p0[j]-p1[j] that cross, skipping
    pairs within ``adjacent`` indices of each other on the same ring (rings of length closed_n).

    Sweep on x: segments sorted by their left end are compared, a chunk at a time, only with
    the later ones that start before the chunk's right-most end.
    """
    m = len(p0)
    lo = np.minimum(p0, p1)
    hi = np.maximum(p0, p1)
    ring = np.zeros(m, dtype=np.int64) if ring_ids is None else np.asarray(ring_ids)
    n = closed_n or m
    pos = np.arange(m) % n
    order = np.argsort(lo[:, 0], kind="stable")
    lo_s, hi_s, ring_s, pos_s = lo[order], hi[order], ring[order], pos[order]
    found: list[tuple[int, int]] = []
    chunk = 128
    for c0 in range(0, m, chunk):
        c1 = min(c0 + chunk, m)
        e = int(np.searchsorted(lo_s[:, 0], hi_s[c0:c1, 0].max(), side="right"))
        a = np.arange(c0, c1)[:, None]
        b = np.arange(c0, e)[None, :]
        ov = ((b > a) & (lo_s[b, 0] <= hi_s[a, 0]) & (lo_s[b, 1] <= hi_s[a, 1]) & (hi_s[b, 1] >= lo_s[a, 1]))
        dpos = np.abs(pos_s[a] - pos_s[b])
        dpos = np.minimum(dpos, n - dpos)
        ov &= ~((ring_s[a] == ring_s[b]) & (dpos <= adjacent))
        ii, jj = np.nonzero(ov)
        if len(ii) == 0:
            continue
        ia = order[ii + c0]
        jb = order[jj + c0]
        hit = _segments_cross(p0[ia], p1[ia], p0[jb], p1[jb])
        for x, y in zip(ia[hit], jb[hit]):
            found.append((int(min(x, y)), int(max(x, y))))
    found.sort()
    return found[:1] if first_only else found


def _check_polyline_simple(src: str, pts: np.ndarray) -> None:
    p1 = np.roll(pts, -1, axis=0)
    pairs = _crossing_pairs(pts, p1, adjacent=1)
    if pairs:
        i, j = pairs[0]
        raise _err(src, "centerline", f"self-intersecting (segments {i} and {j} cross)")


def _vertex_curvature(pts: np.ndarray) -> np.ndarray:
    """Signed curvature (1/m, left positive) at each vertex of a closed polyline."""
    d_in = pts - np.roll(pts, 1, axis=0)
    d_out = np.roll(pts, -1, axis=0) - pts
    a_in = np.arctan2(d_in[:, 1], d_in[:, 0])
    a_out = np.arctan2(d_out[:, 1], d_out[:, 0])
    turn = (a_out - a_in + np.pi) % (2 * np.pi) - np.pi
    ds = 0.5 * (np.hypot(*d_in.T) + np.hypot(*d_out.T))
    return turn / ds


def _nearest_control(raw: np.ndarray, p: np.ndarray) -> int:
    return int(np.argmin(np.hypot(*(raw - p).T)))


def _check_curvature(src: str, pts: np.ndarray, raw: np.ndarray, width: float, min_radius: float | None) -> None:
    k = np.abs(_vertex_curvature(pts))
    # smooth over 3 samples so that a single kink is judged by its neighbourhood
    k3 = (np.roll(k, 1) + k + np.roll(k, -1)) / 3
    i = int(np.argmax(k3))
    radius = 1.0 / max(k3[i], 1e-12)
    need = max(width / 2, MIN_RADIUS if min_radius is None else min_radius)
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


def _check_edges(src: str, track: Track) -> None:
    left, right = track.edges(track.half_width + 0.25)
    n = len(left)
    p0 = np.concatenate([left, right])
    p1 = np.concatenate([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
    ring = np.repeat([0, 1], n)
    pairs = _crossing_pairs(p0, p1, adjacent=2, closed_n=n, ring_ids=ring)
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
        out.append(Obstacle(x, y, length, wid, ang))
    return out


# ----------------------------------------------------------------------------------------
# interpolation


def simplify_closed(pts: np.ndarray, tol: float = 0.02, max_run: int = 24) -> np.ndarray:
    """Drop vertices of the closed polyline ``pts`` while every dropped vertex stays within
    ``tol`` metres of the chord that replaces it (at most ``max_run`` segments merged)."""
    p = pts.tolist()
    n = len(p)
    keep = [0]
    i = 0
    while True:
        ax, ay = p[i]
        best = i + 1
        for j in range(i + 2, min(i + max_run, n) + 1):
            bx, by = p[j % n]
            dx, dy = bx - ax, by - ay
            length = math.hypot(dx, dy)
            if length < 1e-9:
                break
            ok = True
            for k in range(i + 1, j):
                qx, qy = p[k]
                if abs((qx - ax) * dy - (qy - ay) * dx) > tol * length:
                    ok = False
                    break
            if not ok:
                break
            best = j
        if best >= n:
            break
        keep.append(best)
        i = best
    return pts[keep]


def _densify(pts: np.ndarray, spacing: float) -> np.ndarray:
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        m = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(m)[:, None] / m
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def _catmull_rom_closed(pts: np.ndarray, spacing: float) -> np.ndarray:
    """Centripetal Catmull-Rom spline through the closed polygon ``pts``, sampled about every
    ``spacing`` metres (the control points themselves are kept).

    The knot values are computed per segment in Python floats and the samples all at once
    (the same floating-point operations, element by element, as a per-segment loop)."""
    n = len(pts)
    rows = []  # per segment: t1, t2, t3, m
    for i in range(n):
        p0, p1, p2, p3 = pts[(i - 1) % n], pts[i], pts[(i + 1) % n], pts[(i + 2) % n]
        seg = float(np.hypot(*(p2 - p1)))
        m = max(1, int(math.ceil(seg / spacing)))
        t1 = 0.0 + max(np.hypot(*(p1 - p0)), 1e-9) ** 0.5
        t2 = t1 + max(seg, 1e-9) ** 0.5
        t3 = t2 + max(np.hypot(*(p3 - p2)), 1e-9) ** 0.5
        rows.append((t1, t2, t3, m))
    t1s = np.array([r[0] for r in rows])
    t2s = np.array([r[1] for r in rows])
    t3s = np.array([r[2] for r in rows])
    ms = np.array([r[3] for r in rows])
    seg_of = np.repeat(np.arange(n), ms)
    k = np.arange(len(seg_of)) - np.repeat(np.cumsum(ms) - ms, ms)
    t1 = t1s[seg_of][:, None]
    t2 = t2s[seg_of][:, None]
    t3 = t3s[seg_of][:, None]
    m = ms[seg_of][:, None]
    t0 = 0.0
    t = t1 + (t2 - t1) * k[:, None].astype(np.float64) / m
    p0 = pts[(seg_of - 1) % n]
    p1 = pts[seg_of]
    p2 = pts[(seg_of + 1) % n]
    p3 = pts[(seg_of + 2) % n]
    a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
    a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
    a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
    b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
    b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
    return (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2


# ----------------------------------------------------------------------------------------
# loading


def list_tracks() -> list[str]:
    """Names of the built-in tracks (files in ``drivesim/track_files``)."""
    return sorted(p.stem for p in TRACK_DIR.glob("*.toml"))


def load_track(name_or_path: "str | os.PathLike[str] | Track") -> Track:
    """Load a built-in track by name, a track file by path, or ``"random:SEED"``.

    Raises :class:`TrackError` for an unknown name, a missing file or an invalid file.
    """
    if isinstance(name_or_path, Track):
        return name_or_path
    spec = os.fspath(name_or_path)
    if spec.startswith("random:"):
        seed_text = spec.split(":", 1)[1]
        try:
            seed = int(seed_text)
        except ValueError:
            raise TrackError(f"{spec}: track: the seed after 'random:' must be an integer, got {seed_text!r}") from None
        return generate_track(seed)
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
                             start=data.get("start"), smooth=smooth, description=desc, source=src)


# ----------------------------------------------------------------------------------------
# generator


@lru_cache(maxsize=256)
def generate_track(seed: int) -> Track:
    """A random closed track from ``seed`` (always valid; deterministic across processes).

    Star-shaped around the origin: 8 to 14 control points at jittered angles, radii between
    roughly 40 and 170 m, width 10 to 14 m, minimum radius of curvature 12 m (or the width),
    driven clockwise or anticlockwise, starting at any control point; invalid draws are
    redrawn from the same seeded generator.
    """
    seed = int(seed)
    rng = np.random.default_rng(seed)
    last: Exception | None = None
    for _ in range(200):
        k = int(rng.integers(8, 15))
        base = rng.uniform(90.0, 170.0)
        ang = 2 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k
        rad = base * rng.uniform(0.35, 1.0, k)
        width = float(rng.uniform(10.0, 14.0))
        pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        pts = np.round(pts, 2)
        if rng.random() < 0.5:  # clockwise half of the time
            pts = pts[::-1]
        pts = np.roll(pts, -int(rng.integers(0, k)), axis=0)  # start anywhere
        try:
            return Track.from_points(f"random:{seed}", width, pts, description=f"generated from seed {seed}",
                                     source=f"random:{seed}", min_radius=max(12.0, width))
        except TrackError as e:
            last = e
    raise RuntimeError(f"generate_track({seed}): no valid track after 200 draws ({last})")
