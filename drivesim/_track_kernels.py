"""Compiled geometry of track generation and wall building (numba), for cheap resets.

Every reset of ``drivesim/RandomTrack-v0`` generates a track (most of the generator's draws are
rejected as too tightly curved, about 11 a track) and simplifies its two walls; in numpy and
Python these cost milliseconds, compiled microseconds. Neither kernel decides anything alone,
so neither can change a number:

- :func:`max_smoothed_curvature` estimates what ``drivesim.tracks._check_curvature`` measures
  (the largest curvature of the Catmull-Rom resampling, smoothed over 3 samples); the generator
  rejects a draw without building it only when the estimate is clearly past the limit, and
  every other draw goes through ``Track.from_points`` as before;
- :func:`simplify_closed_keep` runs the loop of :func:`drivesim.polyline.simplify_closed` with
  ``sqrt`` where Python uses ``math.hypot`` (the two may differ in the last bit) and says when a
  comparison came close enough for that bit to matter; the caller then runs the Python loop.

Imported on first use (numba's import is not paid by ``import drivesim``); ``cache=True``
keeps the machine code between processes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def max_smoothed_curvature(pts, spacing):
    """The largest ``(|k[i-1]| + |k[i]| + |k[i+1]|) / 3`` over the vertex curvatures ``k`` of the
    centripetal Catmull-Rom spline through the closed polygon ``pts`` (n, 2), sampled as
    :func:`drivesim.polyline.catmull_rom_closed` samples it; NaN if any is NaN."""
    n = pts.shape[0]
    counts = np.empty(n, np.int64)
    total = 0
    for i in range(n):
        j = (i + 1) % n
        m = max(1, int(math.ceil(math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1]) / spacing)))
        counts[i] = m
        total += m
    xy = np.empty((total, 2))
    row = 0
    for i in range(n):
        i0, i2, i3 = (i - 1) % n, (i + 1) % n, (i + 2) % n
        d01 = math.hypot(pts[i, 0] - pts[i0, 0], pts[i, 1] - pts[i0, 1])
        d12 = math.hypot(pts[i2, 0] - pts[i, 0], pts[i2, 1] - pts[i, 1])
        d23 = math.hypot(pts[i3, 0] - pts[i2, 0], pts[i3, 1] - pts[i2, 1])
        t1 = math.sqrt(max(d01, 1e-9))
        t2 = t1 + math.sqrt(max(d12, 1e-9))
        t3 = t2 + math.sqrt(max(d23, 1e-9))
        m = counts[i]
        for k in range(m):
            t = t1 + (t2 - t1) * k / m
            for c in range(2):
                p0, p1, p2, p3 = pts[i0, c], pts[i, c], pts[i2, c], pts[i3, c]
                a1 = (t1 - t) / t1 * p0 + t / t1 * p1
                a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
                a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
                b1 = (t2 - t) / t2 * a1 + t / t2 * a2
                b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
                xy[row, c] = (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2
            row += 1
    curv = np.empty(total)
    for i in range(total):
        h, j = (i - 1) % total, (i + 1) % total
        ix, iy = xy[i, 0] - xy[h, 0], xy[i, 1] - xy[h, 1]
        ox, oy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
        turn = (math.atan2(oy, ox) - math.atan2(iy, ix) + math.pi) % (2 * math.pi) - math.pi
        curv[i] = abs(turn / (0.5 * (math.hypot(ix, iy) + math.hypot(ox, oy))))
    best = 0.0
    for i in range(total):
        k3 = (curv[(i - 1) % total] + curv[i] + curv[(i + 1) % total]) / 3
        if k3 != k3:
            return k3
        best = max(best, k3)
    return best


@njit(cache=True)
def simplify_closed_keep(p, tol, max_run, margin):
    """``(kept vertex indices, unsure)``: the loop of :func:`drivesim.polyline.simplify_closed`
    on the closed polyline ``p`` (n, 2); ``unsure`` when a comparison with a chord's length came
    within ``margin`` (relative) of flipping, where Python's ``math.hypot`` could decide it
    otherwise than ``sqrt``."""
    n = p.shape[0]
    keep = np.empty(n + 1, np.int64)
    keep[0] = 0
    kept = 1
    unsure = False
    i = 0
    while True:
        ax, ay = p[i, 0], p[i, 1]
        best = i + 1
        for j in range(i + 2, min(i + max_run, n) + 1):
            dx, dy = p[j % n, 0] - ax, p[j % n, 1] - ay
            length = math.sqrt(dx * dx + dy * dy)
            if abs(length - 1e-9) <= margin * 1e-9:
                unsure = True
            if length < 1e-9:
                break
            limit = tol * length
            ok = True
            for k in range(i + 1, j):
                off = abs((p[k, 0] - ax) * dy - (p[k, 1] - ay) * dx)
                if abs(off - limit) <= margin * limit:
                    unsure = True
                if off > limit:
                    ok = False
                    break
            if not ok:
                break
            best = j
        if best >= n:
            break
        keep[kept] = best
        kept += 1
        i = best
    return keep[:kept], unsure
