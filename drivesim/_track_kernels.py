"""Compiled geometry of track generation and wall building (numba), for cheap resets.

Every reset of ``drivesim/RandomTrack-v0`` generates a track (most of the generator's draws are
rejected as too tightly curved, about 11 a track) and simplifies its two walls; in numpy and
Python these cost milliseconds, compiled microseconds. None of them changes a number:

- :func:`curves_tighter_than` estimates what ``drivesim.tracks._check_curvature`` measures
  (the largest curvature of the Catmull-Rom resampling, smoothed over 3 samples); the generator
  rejects a draw without building it only when the estimate is clearly past the limit, and
  every other draw goes through ``Track.from_points`` as before;
- :func:`crossing_candidates` is :func:`drivesim.polyline.crossing_pairs`'s search as a loop:
  the same pairs tested by the same arithmetic (subtractions, products and comparisons, exact
  in IEEE floats and not fused by numba), so the same pairs found;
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
def curves_tighter_than(pts, spacing, limit):
    """True when some ``(|k[i-1]| + |k[i]| + |k[i+1]|) / 3`` exceeds ``limit``, over the vertex
    curvatures ``k`` of the centripetal Catmull-Rom spline through the closed polygon ``pts``
    (n, 2), sampled as :func:`drivesim.polyline.catmull_rom_closed` samples it (False if a NaN
    comes first)."""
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
    # segment s runs from sample s to s + 1: its direction and length, each computed once
    angle = np.empty(total)
    length = np.empty(total)
    for i in range(total):
        j = (i + 1) % total
        dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
        angle[i] = math.atan2(dy, dx)
        length[i] = math.hypot(dx, dy)
    # vertex i turns from segment i - 1 to segment i; judged in order, stopping at the first excess
    curv = np.empty(total)
    for i in range(total):
        h = (i - 1) % total
        turn = (angle[i] - angle[h] + math.pi) % (2 * math.pi) - math.pi
        curv[i] = abs(turn / (0.5 * (length[h] + length[i])))
        if i >= 2:
            k3 = (curv[i - 2] + curv[i - 1] + curv[i]) / 3
            if k3 > limit:
                return True
            if k3 != k3:
                return False
    for i in (0, total - 1):  # the two smoothing windows that wrap round
        k3 = (curv[(i - 1) % total] + curv[i] + curv[(i + 1) % total]) / 3
        if k3 > limit:
            return True
    return False


@njit(cache=True)
def crossing_candidates(p0, p1, order, adjacent, n, ring):
    """The crossing pairs of :func:`drivesim.polyline.crossing_pairs` (its arguments, with
    ``order`` the stable sort of the segments by their left ends), as (k, 2) rows ``(i, j)``,
    ``i < j``, unsorted: every pair whose closed bounding boxes overlap, not within ``adjacent``
    of each other on the same ring, tested by :func:`drivesim.polyline.segments_cross` with the
    earlier in ``order`` as its first segment (the test is not symmetric when one segment's ends
    are both on the other's line)."""
    m = p0.shape[0]
    lo = np.empty((m, 2))
    hi = np.empty((m, 2))
    for i in range(m):
        for c in range(2):
            lo[i, c] = min(p0[i, c], p1[i, c])
            hi[i, c] = max(p0[i, c], p1[i, c])
    out = np.empty((16, 2), np.int64)
    found = 0
    for sa in range(m):
        a = order[sa]
        for sb in range(sa + 1, m):
            b = order[sb]
            if not lo[b, 0] <= hi[a, 0]:
                break  # sorted by left end: no later segment reaches back to a
            if not (lo[b, 1] <= hi[a, 1] and hi[b, 1] >= lo[a, 1]):
                continue
            if ring[a] == ring[b]:
                d = abs(a % n - b % n)
                if min(d, n - d) <= adjacent:
                    continue
            if _segments_cross(p0[a, 0], p0[a, 1], p1[a, 0], p1[a, 1], p0[b, 0], p0[b, 1], p1[b, 0], p1[b, 1]):
                if found == out.shape[0]:
                    grown = np.empty((2 * found, 2), np.int64)
                    grown[:found] = out
                    out = grown
                out[found, 0] = min(a, b)
                out[found, 1] = max(a, b)
                found += 1
    return out[:found]


@njit(cache=True)
def _orient(px, py, qx, qy, rx, ry):
    return (qx - px) * (ry - py) - (qy - py) * (rx - px)


@njit(cache=True)
def _segments_cross(a0x, a0y, a1x, a1y, b0x, b0y, b1x, b1y):
    """:func:`drivesim.polyline.segments_cross` for one pair: the same operations, in order."""
    o1 = _orient(a0x, a0y, a1x, a1y, b0x, b0y)
    o2 = _orient(a0x, a0y, a1x, a1y, b1x, b1y)
    o3 = _orient(b0x, b0y, b1x, b1y, a0x, a0y)
    o4 = _orient(b0x, b0y, b1x, b1y, a1x, a1y)
    return (o1 * o2 <= 0) and (o3 * o4 <= 0) and not (o1 == 0 and o2 == 0)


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
