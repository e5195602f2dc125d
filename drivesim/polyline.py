"""Geometry of closed polylines (numpy, metres): crossing segments, vertex curvature,
simplification, and the densified or Catmull-Rom-smoothed resampling that turns a track
file's control points into the centreline. Pure functions; :mod:`drivesim.tracks` turns their
findings into :class:`drivesim.TrackError` messages.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["segments_cross", "crossing_pairs", "vertex_curvature", "simplify_closed", "densify", "catmull_rom_closed"]


def segments_cross(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Proper-or-touching intersection test, vectorised over broadcast arrays of shape (..., 2)."""

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    o1 = orient(a0, a1, b0)
    o2 = orient(a0, a1, b1)
    o3 = orient(b0, b1, a0)
    o4 = orient(b0, b1, a1)
    return (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~((o1 == 0) & (o2 == 0))


def crossing_pairs(p0: np.ndarray, p1: np.ndarray, adjacent: int, closed_n: int | None = None,
                    ring_ids: np.ndarray | None = None, first_only: bool = True) -> list[tuple[int, int]]:
    """Index pairs (i < j), sorted, of segments p0[i]-p1[i] and p0[j]-p1[j] that cross, skipping
    pairs within ``adjacent`` indices of each other on the same ring (rings of length closed_n).

    Compiled (:func:`drivesim._track_kernels.crossing_candidates`: every new track's edges are
    checked at every reset); finite input only, else :func:`_crossing_pairs_sweep`, the numpy
    sweep it replaces, which finds the same pairs."""
    p0 = np.ascontiguousarray(p0, dtype=np.float64)
    p1 = np.ascontiguousarray(p1, dtype=np.float64)
    if not (np.isfinite(p0).all() and np.isfinite(p1).all()):
        return _crossing_pairs_sweep(p0, p1, adjacent, closed_n, ring_ids, first_only)
    from ._track_kernels import crossing_candidates  # numba: imported on first use

    m = len(p0)
    ring = np.zeros(m, dtype=np.int64) if ring_ids is None else np.ascontiguousarray(ring_ids, dtype=np.int64)
    order = np.argsort(np.minimum(p0[:, 0], p1[:, 0]), kind="stable")
    found = sorted(map(tuple, crossing_candidates(p0, p1, order, int(adjacent), int(closed_n or m), ring).tolist()))
    return found[:1] if first_only else found


def _crossing_pairs_sweep(p0: np.ndarray, p1: np.ndarray, adjacent: int, closed_n: int | None = None,
                          ring_ids: np.ndarray | None = None, first_only: bool = True) -> list[tuple[int, int]]:
    """:func:`crossing_pairs` in numpy. Sweep on x: segments sorted by their left end are
    compared, a chunk at a time, only with the later ones that start before the chunk's
    right-most end."""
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
        hit = segments_cross(p0[ia], p1[ia], p0[jb], p1[jb])
        for x, y in zip(ia[hit], jb[hit]):
            found.append((int(min(x, y)), int(max(x, y))))
    found.sort()
    return found[:1] if first_only else found


def vertex_curvature(pts: np.ndarray) -> np.ndarray:
    """Signed curvature (1/m, left positive) at each vertex of a closed polyline."""
    d_in = pts - np.roll(pts, 1, axis=0)
    d_out = np.roll(pts, -1, axis=0) - pts
    a_in = np.arctan2(d_in[:, 1], d_in[:, 0])
    a_out = np.arctan2(d_out[:, 1], d_out[:, 0])
    turn = (a_out - a_in + np.pi) % (2 * np.pi) - np.pi
    ds = 0.5 * (np.hypot(*d_in.T) + np.hypot(*d_out.T))
    return turn / ds


def smoothed_curvature(pts: np.ndarray, absolute: bool = False) -> np.ndarray:
    """:func:`vertex_curvature` (or its magnitude, ``absolute``) averaged over each vertex and its
    two neighbours: a sampled spline's curvature less its rounding, and a single kink judged by
    its neighbourhood (the measure a track's curvature check and its readers use)."""
    k = vertex_curvature(pts)
    if absolute:
        k = np.abs(k)
    return (np.roll(k, 1) + k + np.roll(k, -1)) / 3


def simplify_closed(pts: np.ndarray, tol: float = 0.02, max_run: int = 24) -> np.ndarray:
    """Drop vertices of the closed polyline ``pts`` while every dropped vertex stays within
    ``tol`` metres of the chord that replaces it (at most ``max_run`` segments merged).

    Compiled (:mod:`drivesim._track_kernels`: a new track's walls at every reset); the vertices
    kept are those of the plain loop, :func:`_simplify_closed_loop`, which decides the rare
    comparisons that came too close for the compiled one to be sure of."""
    from ._track_kernels import simplify_closed_keep  # numba: imported on first use

    keep, unsure = simplify_closed_keep(np.ascontiguousarray(pts, dtype=np.float64), float(tol), int(max_run), 1e-9)
    if unsure:
        return _simplify_closed_loop(pts, tol, max_run)
    return pts[keep]


def _simplify_closed_loop(pts: np.ndarray, tol: float = 0.02, max_run: int = 24) -> np.ndarray:
    """:func:`simplify_closed` as a plain Python loop (chord lengths by ``math.hypot``)."""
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


def densify(pts: np.ndarray, spacing: float) -> np.ndarray:
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        m = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(m)[:, None] / m
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def catmull_rom_closed(pts: np.ndarray, spacing: float) -> np.ndarray:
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
