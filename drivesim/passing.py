"""The reference driver's traffic rules (:class:`drivesim.ReferenceDriver` with traffic): which car
it follows, and whether and on which side it moves across to pass it. Apart from the driver's path
and speed planning so that each reads on its own."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TrafficPlanner", "LEFT_BIAS"]

#: pass_side="left" passes on the right only where that side is this much nearer the car (m across)
LEFT_BIAS = 1.5


class TrafficPlanner:
    """The reference driver's traffic rules: which car it follows, and whether and where it
    moves across to pass it. ``__call__`` returns ``(shift, follow)``: metres to move beside
    the planned path, and ``(gap, closing speed, its speed, edging out)`` to the car it follows (or
    None; edging out: it is the car being passed, still partly in the way)."""

    shift_rate = 2.5  # how fast it moves across, m/s
    headway = 2.0  # a passing lane must be clear this many seconds of closing speed ahead
    look_ahead = 90.0  # cars this far ahead (m, centre to centre) are followed or passed

    def __init__(self, side_gap: float = 1.6, prefer_left: bool = False) -> None:
        self.side_gap = side_gap  # wanted gap between the car's side and the car it passes, m
        self.prefer_left = prefer_left  # pass on the left unless the right is LEFT_BIAS m nearer
        self.reset()

    def reset(self) -> None:
        self.shift = 0.0
        self.target = 0.0
        self.passing = -1
        self.reversing = False

    def __call__(self, sim, driver, i: int, x: float, y: float, v: float):
        fleet = sim.fleet
        track = sim.track
        p = sim.car.p
        L = track.length
        cx, cy = track.centerline[i]
        nx, ny = track.normals[i]
        d_me = (x - cx) * nx + (y - cy) * ny
        base = driver._offset[i]
        ds = (fleet.s - sim.progress.s + L / 2) % L - L / 2  # centre to centre, + ahead
        band = p.width + 0.8
        lane = base + self.target
        near = (ds > 0) & (ds < self.look_ahead)
        in_way = near & ((np.abs(fleet.offset - d_me) < band) | (np.abs(fleet.offset - lane) < band))
        leader = int(np.flatnonzero(in_way)[np.argmin(ds[in_way])]) if in_way.any() else -1
        room = track.half_width - p.width / 2 - 0.7
        if self.passing >= 0 and ds[self.passing] < -(p.length + 4.0) and self._clear(fleet, ds, base, band, v):
            self.passing = -1
            self.target = 0.0  # passed: back to the planned path
        if leader >= 0 and leader != self.passing and fleet.speed[leader] < v - 1.0 or (
                leader >= 0 and fleet.speed[leader] < 1.0 and leader != self.passing):
            best = None
            for side in (1.0, -1.0):
                cand = fleet.offset[leader] + side * (p.width + self.side_gap)
                if abs(cand) <= room and self._clear(fleet, ds, cand, band, v, ahead=ds[leader] + 30.0):
                    # the left is tried first; "left" keeps it unless the right is LEFT_BIAS m nearer
                    bias = LEFT_BIAS if self.prefer_left else 0.0
                    if best is None or abs(cand - d_me) + bias < abs(best - d_me):
                        best = cand
            if best is not None:
                self.passing = leader
                self.target = best - base
        step = self.shift_rate * sim.step_dt
        dl = self.target - self.shift
        self.shift = self.target if abs(dl) <= step else self.shift + math.copysign(step, dl)
        follow = None
        self.reversing = self.reversing and leader >= 0 and leader == self.passing
        clear_side = p.width + 0.3  # centre offsets this far apart: the car being passed is not in the way
        if leader >= 0 and not (leader == self.passing and abs(fleet.offset[leader] - d_me) >= clear_side):
            gap = float(ds[leader]) - p.length
            edging_out = leader == self.passing
            if edging_out:
                gap -= 2.0 * (clear_side - abs(fleet.offset[leader] - d_me))
                if gap < 1.0 and abs(v) < 0.5:
                    self.reversing = True
                elif gap > 6.0:
                    self.reversing = False
            follow = (gap, v - float(fleet.speed[leader]), float(fleet.speed[leader]), edging_out)
        return self.shift, follow

    def _clear(self, fleet, ds, lane: float, band: float, v: float, ahead: float = 25.0) -> bool:
        """No car near ``lane`` from a little behind (more if it is faster) to ``ahead`` m ahead."""
        behind = -8.0 - 3.0 * np.maximum(0.0, fleet.speed - v)
        return not ((np.abs(fleet.offset - lane) < band) & (ds > behind) & (ds < ahead)).any()
