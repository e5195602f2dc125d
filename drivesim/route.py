"""The road ahead as a navigation map gives it: :class:`RoutePreview` (``observe_route``).

A car's rays end at ``ray_range`` (50 m by default), but a car at 34 m/s needs about 90 m to
brake for a hairpin on dry asphalt, and several times that on snow. Real cars know the bends
ahead from a map and their position on it (GPS + map matching); this reading is that map:

| reading | meaning | range |
|---|---|---|
| 0 | lateral offset from the centreline / half the road's width (+ = left of it) | [-1, 1] |
| 1 .. len(ROUTE_EDGES) - 1 | the sharpest signed curvature of the centreline in each distance band ahead, times ``CURVATURE_SCALE`` (+ = bending left) | [-1, 1] |

The bands (``ROUTE_EDGES``, metres along the centreline from the car's projection) are narrow
near the car and wider far off, as the precision a driver needs falls with the distance; a
band's reading is its sharpest vertex, so a short hairpin is never stepped over. It reads only
the road's geometry: obstacles and traffic are for the rays to see.
"""

from __future__ import annotations

import math

import numpy as np

from .polyline import smoothed_curvature
from .tracks import Track

__all__ = ["RoutePreview", "ROUTE_EDGES", "ROUTE_DIMS", "CURVATURE_SCALE"]

#: band edges ahead of the car, metres (200 m: braking from 25 m/s on snow, friction 0.3)
ROUTE_EDGES = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 65.0, 80.0, 100.0, 125.0, 150.0, 200.0)
#: readings ``observe_route`` appends: the lateral offset, then one per band
ROUTE_DIMS = len(ROUTE_EDGES)
#: a curvature of 1 / CURVATURE_SCALE (a 10 m radius, tighter than any generated bend) reads 1
CURVATURE_SCALE = 10.0


class RoutePreview:
    """The route readings of one track, precomputed once per track."""

    def __init__(self, track: Track):
        k = np.clip(smoothed_curvature(track.centerline) * CURVATURE_SCALE, -1.0, 1.0)
        L = track.length
        tiles = 2 + math.ceil(ROUTE_EDGES[-1] / L)  # the bands may wrap round a short track more than once
        s0 = track.cum_s[:-1]
        self._s = np.concatenate([s0 + j * L for j in range(tiles)])
        self._k = np.tile(k, tiles)
        self._edges = np.asarray(ROUTE_EDGES)
        self._half_width = track.half_width
        self._cx = track.centerline[:, 0].tolist()
        self._cy = track.centerline[:, 1].tolist()
        self._nx = track.normals[:, 0].tolist()
        self._ny = track.normals[:, 1].tolist()

    def readings(self, segment: int, s: float, x: float, y: float) -> np.ndarray:
        """The readings for a car at ``(x, y)`` whose projection is on ``segment``, ``s`` m along."""
        i = segment
        lateral = ((x - self._cx[i]) * self._nx[i] + (y - self._cy[i]) * self._ny[i]) / self._half_width
        idx = np.searchsorted(self._s, s + self._edges)  # first vertex at or past each edge
        # band j is vertices idx[j]:idx[j + 1] (idx[j] alone when it holds none); the last slice runs off the end
        sharpest_left = np.maximum.reduceat(self._k, idx)[:-1]
        sharpest_right = np.minimum.reduceat(self._k, idx)[:-1]
        bends = np.where(sharpest_left >= -sharpest_right, sharpest_left, sharpest_right)
        out = np.empty(ROUTE_DIMS, np.float32)
        out[0] = -1.0 if lateral < -1.0 else (1.0 if lateral > 1.0 else lateral)
        out[1:] = bends
        return out
