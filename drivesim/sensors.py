"""Ray-cast range sensors and a clearance query on a pymunk space.

The env casts rays in a query-only copy of the static world indexed by a spatial hash
(4 m cells: ~2 us a ray on any track, where the physics space's bounding-box tree costs 3 to 6
times as much on tracks of 1000+ segments, and a hash in the physics space itself would make
every physics step ~10x dearer).

Rays start at the car's centre and are measured from it (metres). They see every shape
whose category is in ``mask`` (walls, obstacles, other cars) except the shapes of the
car's own ``group``. The hot path calls Chipmunk through pymunk's cffi binding directly
(about 2 us a ray instead of 4); if that private binding is missing it falls back to
``Space.segment_query_first``.

Traffic cars are not in the query space: :meth:`drivesim.fleet.Fleet.cast_rays` intersects
the rays with their boxes analytically and lowers the walls' readings where a car is nearer.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from .car import CAT_CAR, CAT_OBSTACLE, CAT_WALL

from .chipmunk import AVAILABLE as _RAW, ffi as _ffi, lib as _lib  # the private binding, probed once

ALL_CATEGORIES = 0xFFFFFFFF
#: what a ray hit (:meth:`RaySensor.cast_with_kinds`; the env's ``ray_hit_info`` divides by 3)
HIT_NOTHING, HIT_WALL, HIT_OBSTACLE, HIT_CAR = 0, 1, 2, 3


#: ``ray_layout="forward"``: a ray's angle is ``fov / 2 * (a u + (1 - a) u^3)`` for ``u`` evenly
#: spaced in [-1, 1], so the rays ahead are this share of the even spacing apart (and those at
#: the edges 3 - 2a times it)
FORWARD_SPACING = 0.35
RAY_LAYOUTS = ("uniform", "forward")


def ray_angles(num_rays: int, fov: float, layout: str = "uniform") -> np.ndarray:
    """The rays' angles (radians, right to left, 0 = ahead): evenly spread over ``fov``
    (``"uniform"``; 360 = all round without repeating the rear ray), or packed ahead
    (``"forward"``, :data:`FORWARD_SPACING`), where a small box far down the road falls between
    evenly spread rays (64 over 240 degrees are 2 m apart at 30 m)."""
    if layout not in RAY_LAYOUTS:
        raise ValueError(f"ray layout {layout!r}: unknown (known: {', '.join(RAY_LAYOUTS)})")
    if num_rays == 1:
        return np.zeros(1)
    if layout == "uniform":
        if fov >= 360.0:
            return np.radians(-180.0 + 360.0 * (np.arange(num_rays) + 0.5) / num_rays)
        return np.radians(np.linspace(-fov / 2, fov / 2, num_rays))
    u = np.linspace(-1.0, 1.0, num_rays)
    if fov >= 360.0:  # the rear ray at both ends would repeat: stop short of it
        u = u * (num_rays - 1) / num_rays
    return np.radians(fov / 2 * (FORWARD_SPACING * u + (1 - FORWARD_SPACING) * u ** 3))


class RaySensor:
    """``num_rays`` rays spread over ``fov`` degrees (centred on the heading; 360 = all round,
    without repeating the rear ray) as ``layout`` says (:func:`ray_angles`), each ``ray_range``
    metres long."""

    def __init__(self, space: pymunk.Space, num_rays: int = 16, fov: float = 240.0, ray_range: float = 50.0,
                 group: int = 1, mask: int = CAT_WALL | CAT_OBSTACLE | CAT_CAR, nearest_space: pymunk.Space | None = None,
                 layout: str = "uniform"):
        self.space = space
        self.nearest_space = space if nearest_space is None else nearest_space
        self.num_rays = int(num_rays)
        self.fov = float(fov)
        self.ray_range = float(ray_range)
        self.group = group
        self.mask = mask
        self.angles = angles = ray_angles(self.num_rays, self.fov, layout)
        self._dirs = [(math.cos(a), math.sin(a)) for a in angles]
        self.dirs = np.column_stack([np.cos(angles), np.sin(angles)])  # relative to the heading (the traffic's rays)
        self.filter = pymunk.ShapeFilter(group=group, categories=ALL_CATEGORIES, mask=mask)
        self.clear_filter = pymunk.ShapeFilter(group=group, categories=ALL_CATEGORIES, mask=CAT_WALL | CAT_OBSTACLE)
        if _RAW:
            self._info = _ffi.new("cpSegmentQueryInfo *")
            self._pinfo = _ffi.new("cpPointQueryInfo *")
            self._cfilter = _ffi.new("cpShapeFilter *", (group, ALL_CATEGORIES, mask))[0]
            self._cclear = _ffi.new("cpShapeFilter *", (group, ALL_CATEGORIES, CAT_WALL | CAT_OBSTACLE))[0]
            self._cwalls = _ffi.new("cpShapeFilter *", (group, ALL_CATEGORIES, CAT_WALL))[0]
        self.walls_filter = pymunk.ShapeFilter(group=group, categories=ALL_CATEGORIES, mask=CAT_WALL)

    def cast(self, x: float, y: float, heading: float) -> list[float]:
        """Distances (metres, ``ray_range`` when nothing is hit) for the car at ``(x, y, heading)``."""
        r = self.ray_range
        return [a * r for a in self.cast_fractions(x, y, heading)]

    def cast_fractions(self, x: float, y: float, heading: float) -> list[float]:
        """Distances as fractions of ``ray_range`` (in [0, 1]; 1 when nothing is hit)."""
        c = math.cos(heading)
        s = math.sin(heading)
        r = self.ray_range
        start = (x, y)
        out = []
        if _RAW:
            q = _lib.cpSpaceSegmentQueryFirst
            sp = self.space._space
            info = self._info
            filt = self._cfilter
            for dx, dy in self._dirs:
                q(sp, start, (x + r * (dx * c - dy * s), y + r * (dx * s + dy * c)), 0.0, filt, info)
                out.append(info.alpha)
        else:  # pragma: no cover
            for dx, dy in self._dirs:
                hit = self.space.segment_query_first(start, (x + r * (dx * c - dy * s), y + r * (dx * s + dy * c)), 0.0, self.filter)
                out.append(hit.alpha if hit is not None else 1.0)
        return out

    def cast_with_kinds(self, x: float, y: float, heading: float, kinds: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(fractions, kinds)``: :meth:`cast_fractions` as an array, and what each ray hit
        (:data:`HIT_NOTHING`, :data:`HIT_WALL`, :data:`HIT_OBSTACLE`; zeros if not ``kinds``)."""
        if not kinds:
            return np.array(self.cast_fractions(x, y, heading)), np.zeros(self.num_rays)
        c = math.cos(heading)
        s = math.sin(heading)
        r = self.ray_range
        if _RAW:  # the query space's shapes are bare Chipmunk shapes: read the hit's filter
            # lists, then one array each: a numpy scalar store per ray costs more than the query
            frac, kind = [1.0] * self.num_rays, [float(HIT_NOTHING)] * self.num_rays
            q, categories = _lib.cpSpaceSegmentQueryFirst, _lib.cpShapeGetFilter
            sp, filt, info, null = self.space._space, self._cfilter, self._info, _ffi.NULL
            start = (x, y)
            for k, (dx, dy) in enumerate(self._dirs):
                shape = q(sp, start, (x + r * (dx * c - dy * s), y + r * (dx * s + dy * c)), 0.0, filt, info)
                if shape != null:
                    frac[k] = info.alpha
                    kind[k] = float(HIT_OBSTACLE if categories(shape).categories & CAT_OBSTACLE else HIT_WALL)
            return np.array(frac), np.array(kind)
        frac = np.ones(self.num_rays)  # pragma: no cover
        kind = np.zeros(self.num_rays)  # pragma: no cover
        for k, (dx, dy) in enumerate(self._dirs):  # pragma: no cover
            end = (x + r * (dx * c - dy * s), y + r * (dx * s + dy * c))
            hit = self.space.segment_query_first((x, y), end, 0.0, self.filter)
            if hit is not None:
                frac[k] = hit.alpha
                kind[k] = HIT_OBSTACLE if hit.shape.filter.categories & CAT_OBSTACLE else HIT_WALL
        return frac, kind

    def wall_between(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """True when a wall crosses the segment from ``(x0, y0)`` to ``(x1, y1)`` (what hides an
        object from the car: :mod:`drivesim.objects`)."""
        if _RAW:
            return _lib.cpSpaceSegmentQueryFirst(self.space._space, (x0, y0), (x1, y1), 0.0, self._cwalls,
                                                 self._info) != _ffi.NULL
        return self.space.segment_query_first((x0, y0), (x1, y1), 0.0, self.walls_filter) is not None  # pragma: no cover

    def nearest(self, x: float, y: float, max_distance: float) -> tuple[float, float, float]:
        """``(distance, px, py)``: the nearest wall/obstacle surface point to ``(x, y)`` within
        ``max_distance`` (``(max_distance, x, y)`` if none)."""
        if _RAW:
            info = self._pinfo
            shape = _lib.cpSpacePointQueryNearest(self.nearest_space._space, (x, y), max_distance, self._cclear, info)
            if shape == _ffi.NULL:
                return max_distance, x, y
            return info.distance, info.point.x, info.point.y
        hit = self.nearest_space.point_query_nearest((x, y), max_distance, self.clear_filter)  # pragma: no cover
        if hit is None:  # pragma: no cover
            return max_distance, x, y
        return hit.distance, hit.point.x, hit.point.y  # pragma: no cover
