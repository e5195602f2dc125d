"""Where a car is along the track, and its laps: :class:`Progress`.

A car's position is projected onto the closed centreline at every step by walking from the
segment it was on (a few segments at most: O(1), not a search of the whole track); the signed
arc-length change is the step's progress (wrapped, so crossing the start line is a small
step, not a lap). A lap counts when the cumulative progress passes another full track length,
so driving back and forth over the start line never counts one.

Public attributes (read by the env's ``info``, the renderer and drivers): ``segment``, ``s``
(m along the centreline), ``track_heading`` (rad, of the current segment), ``distance`` (m,
signed, cumulative since reset), ``laps``, ``lap_times`` (s, completed laps) and
``lap_start`` (simulated s at which the current lap began).
"""

from __future__ import annotations

import math

from .tracks import Track

__all__ = ["Progress"]


class Progress:
    """A car's progress along ``track``'s centreline; :meth:`reset` at the start pose, then
    :meth:`project` and :meth:`advance` once per step."""

    def __init__(self, track: Track):
        self.track = track
        self.length = track.length
        # the centreline as plain lists: cheaper than numpy for the per-step walk
        self._cx = track.centerline[:, 0].tolist()
        self._cy = track.centerline[:, 1].tolist()
        self._tx = track.tangents[:, 0].tolist()
        self._ty = track.tangents[:, 1].tolist()
        self._sl = track.seg_len.tolist()
        self._s0 = track.cum_s[:-1].tolist()
        self._hd = track.headings.tolist()
        self._nseg = len(self._cx)
        self._lost = track.half_width + 1.0  # further off than this: search the whole centreline
        self.segment = 0
        self.s = 0.0
        self.s_now = 0.0
        self.track_heading = self._hd[0]
        self.distance = 0.0
        self.laps = 0
        self.lap_times: list[float] = []
        self.lap_start = 0.0

    def reset(self, x: float, y: float) -> None:
        """Start counting at ``(x, y)``: no progress, no laps."""
        seg, s, _ = self.track.project(x, y)
        self.segment = seg
        self.s = s
        self.track_heading = self._hd[seg]
        self.distance = 0.0
        self.laps = 0
        self.lap_times = []
        self.lap_start = 0.0

    def project(self, x: float, y: float) -> float:
        """Project ``(x, y)`` onto the centreline by walking from the last segment; sets
        ``segment``, ``s_now`` and ``track_heading``; returns the distance to the centreline."""
        cx, cy, tx, ty, sl = self._cx, self._cy, self._tx, self._ty, self._sl
        n = self._nseg
        i = self.segment
        dx = x - cx[i]
        dy = y - cy[i]
        t = dx * tx[i] + dy * ty[i]
        for _ in range(64):
            if t > sl[i]:  # beyond the end: try the next segment
                j = i + 1 if i + 1 < n else 0
                dxj = x - cx[j]
                dyj = y - cy[j]
                tj = dxj * tx[j] + dyj * ty[j]
                if tj < 0.0:  # outside a corner: the vertex j is nearest
                    i, t, dx, dy = j, 0.0, dxj, dyj
                    break
                i, t, dx, dy = j, tj, dxj, dyj
            elif t < 0.0:  # before the start: try the previous segment
                j = i - 1 if i > 0 else n - 1
                dxj = x - cx[j]
                dyj = y - cy[j]
                tj = dxj * tx[j] + dyj * ty[j]
                if tj > sl[j]:
                    t = 0.0
                    break
                i, t, dx, dy = j, tj, dxj, dyj
            else:
                break
        ex = dx - t * tx[i]
        ey = dy - t * ty[i]
        dist = math.sqrt(ex * ex + ey * ey)
        if dist > self._lost:  # lost (e.g. teleported): full search
            i, s_full, lat = self.track.project(x, y)
            t = s_full - self._s0[i]
            dist = abs(lat)
        self.segment = i
        self.s_now = self._s0[i] + t
        self.track_heading = self._hd[i]
        return dist

    def advance(self, time: float) -> float:
        """Move to the last projected point at simulated ``time``; returns the step's signed
        progress in metres (and counts a lap, with its time, when one is completed)."""
        s_new = self.s_now
        L = self.length
        delta = s_new - self.s
        if delta > L / 2:
            delta -= L
        elif delta < -L / 2:
            delta += L
        self.s = s_new
        self.distance += delta
        if self.distance >= (self.laps + 1) * L:
            self.laps += 1
            self.lap_times.append(round(time - self.lap_start, 6))
            self.lap_start = time
        return delta

    def lap_progress(self) -> float:
        """The share of the current lap driven, in [0, 1]."""
        lp = self.distance / self.length - self.laps
        return 0.0 if lp < 0.0 else (1.0 if lp > 1.0 else lp)
