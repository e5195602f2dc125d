"""The reference driver's traffic rules (:class:`drivesim.ReferenceDriver` with traffic): which car
it follows, and whether and on which side it moves across to pass it. Apart from the driver's path
and speed planning so that each reads on its own."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["TrafficPlanner", "LEFT_BIAS"]

#: pass_side="left" passes on the right only where that side is this much nearer the car (m across)
LEFT_BIAS = 1.5


class _Scene(NamedTuple):
    """One step's traffic as the planner weighs it, from the car's place on the road."""

    fleet: object  # drivesim.fleet.Fleet: the other cars' s, offset and speed
    ds: np.ndarray  # each car's distance ahead, centre to centre (m, + ahead)
    d_me: float  # the car's own offset from the centre line, m
    base: float  # the planned path's offset here, m
    band: float  # a car this near a lane (centre to centre, across) is in it, m
    reach: float  # centre to centre beside a car being passed, m
    room: float  # the largest offset a line may have, m
    v: float  # the car's speed, m/s
    length: float  # the car's length, m


class TrafficPlanner:
    """The reference driver's traffic rules: which car it follows, and whether and where it
    moves across to pass it. ``__call__`` returns ``(shift, follow)``: metres to move beside
    the planned path, and ``(gap, closing speed, its speed, edging out)`` to the car it follows (or
    None; edging out: it is the car being passed, still partly in the way)."""

    shift_rate = 2.5  # how fast it moves across, m/s
    headway = 2.0  # a passing lane must be clear this many seconds of closing speed ahead
    look_ahead = 90.0  # cars this far ahead (m, centre to centre) are followed or passed
    ramp_distance = 30.0  # pass_line="memoryless": all the way across once the car is this much nearer than look_ahead

    def __init__(self, side_gap: float = 1.6, prefer_left: bool = False, pass_line: str = "fixed") -> None:
        self.side_gap = side_gap  # wanted gap between the car's side and the car it passes, m
        self.prefer_left = prefer_left  # pass on the left unless the right is LEFT_BIAS m nearer
        self.pass_line = pass_line  # ReferenceDriver(pass_line=...): what of the pass is kept from step to step
        self.reset()

    def reset(self) -> None:
        self.shift = 0.0
        self.target = 0.0
        self.passing = -1
        self.side = 0.0  # +1: passing on the left, -1: on the right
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
        scene = _Scene(fleet, ds, d_me, base, band=p.width + 0.8, reach=p.width + self.side_gap,
                       room=track.half_width - p.width / 2 - 0.7, v=v, length=p.length)
        near = (ds > 0) & (ds < self.look_ahead)
        if self.pass_line == "memoryless":
            self._pass_from_here(scene, driver._v[i], self.in_sight(sim, x, y))
            leader = self._leader(scene, near, base + self.target)  # in this step's lane
            # across by the car's distance ahead, not by the time since the pass began
            ramp = (self.look_ahead - float(ds[self.passing])) / self.ramp_distance if self.passing >= 0 else 0.0
            self.shift = self.target * min(1.0, max(0.0, ramp))
        else:
            leader = self._leader(scene, near, base + self.target)  # in the last step's lane
            if self.passing >= 0 and ds[self.passing] < -(p.length + 4.0) and self._clear(scene, base):
                self.passing = -1
                self.target = 0.0  # passed: back to the planned path
            if leader >= 0 and leader != self.passing and fleet.speed[leader] < v - 1.0 or (
                    leader >= 0 and fleet.speed[leader] < 1.0 and leader != self.passing):
                best, best_side = self._choose(scene, leader)
                if best is not None:
                    self.passing = leader
                    self.side = best_side
                    self.target = best - base
            if self.pass_line == "tracking" and self.passing >= 0:
                # the side chosen afresh from where the car is now, and the same gap beside it wherever it has
                # moved: a function of what the car sees now, not of where things were when the pass was chosen
                # (a student's labels then agree with one another); where no side is clear it keeps the last
                best, best_side = self._choose(scene, self.passing)
                if best is not None:
                    self.side = best_side
                line = float(fleet.offset[self.passing]) + self.side * scene.reach
                self.target = max(-scene.room, min(scene.room, line)) - base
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

    @staticmethod
    def _leader(scene: _Scene, near, lane: float) -> int:
        """The nearest car ahead in the car's way or in ``lane``'s (-1: none)."""
        offset, band = scene.fleet.offset, scene.band
        in_way = near & ((np.abs(offset - scene.d_me) < band) | (np.abs(offset - lane) < band))
        return int(np.flatnonzero(in_way)[np.argmin(scene.ds[in_way])]) if in_way.any() else -1

    @staticmethod
    def in_sight(sim, x: float, y: float):
        """``seen(k)``: whether car ``k`` is in sight of the car at ``(x, y)``, not behind a wall (the
        object list's rule, ``observe_objects``): a memoryless pass starts only for a car the student sees."""
        track, fleet, sensor = sim.track, sim.fleet, sim.sensor

        def seen(k: int) -> bool:
            cx, cy, _ = track.point_at(float(fleet.s[k]), float(fleet.offset[k]))
            return not sensor.wall_between(x, y, cx, cy)
        return seen

    def _pass_from_here(self, scene: _Scene, v_plan: float, seen) -> None:
        """pass_line="memoryless": the car to pass, its side and the line past it, from this step's
        state alone. A car is passed while it is on the planned path or the car's own line, from
        ``look_ahead`` ahead until it is ``length + 4`` m behind, if it is slower than the planned speed
        here (not the car's own speed, which a student's mistakes set) or stopped, and in sight (not
        behind a wall: the object list's rule, so that the student sees what the label answers); the
        nearest of them to the back of that window first, on the side ``_choose`` picks from here, or
        where neither side is clear to 30 m past it, a side clear beside the car, to follow whatever is
        on ahead in that lane (what a fixed pass begun earlier goes on doing, without its memory)."""
        self.passing, self.target = -1, 0.0
        fleet, ds = scene.fleet, scene.ds
        window = (ds > -(scene.length + 4.0)) & (ds < self.look_ahead)
        on_line = (np.abs(fleet.offset - scene.base) < scene.band) | (np.abs(fleet.offset - scene.d_me) < scene.band)
        slow = (fleet.speed < v_plan - 1.0) | (fleet.speed < 1.0)
        cars = [k for k in np.flatnonzero(window & on_line & slow) if seen(k)]
        if cars:
            car = int(min(cars, key=lambda k: ds[k]))
            best, side = self._choose(scene, car)
            if best is None:  # no side clear far ahead: a side clear beside the car, to follow what is on ahead
                best, side = self._choose(scene, car, ahead=scene.length + 5.0)
            if best is not None:
                self.passing, self.side, self.target = car, side, best - scene.base

    def _choose(self, scene: _Scene, leader: int, ahead: float | None = None):
        """``(line, side)`` past car ``leader``, ``reach`` m (centre to centre) beside it: the line's
        centre offset, and +1 left or -1 right; (None, None) where neither side has room and is clear
        from a little behind to ``ahead`` m ahead (by default 30 m past the car)."""
        best = best_side = None
        ahead = scene.ds[leader] + 30.0 if ahead is None else ahead
        for side in (1.0, -1.0):
            cand = scene.fleet.offset[leader] + side * scene.reach
            if abs(cand) <= scene.room and self._clear(scene, cand, ahead=ahead):
                # the left is tried first; "left" keeps it unless the right is LEFT_BIAS m nearer
                bias = LEFT_BIAS if self.prefer_left else 0.0
                if best is None or abs(cand - scene.d_me) + bias < abs(best - scene.d_me):
                    best, best_side = cand, side
        return best, best_side

    @staticmethod
    def _clear(scene: _Scene, lane: float, ahead: float = 25.0) -> bool:
        """No car near ``lane`` from a little behind (more if it is faster) to ``ahead`` m ahead."""
        fleet, ds = scene.fleet, scene.ds
        behind = -8.0 - 3.0 * np.maximum(0.0, fleet.speed - scene.v)
        return not ((np.abs(fleet.offset - lane) < scene.band) & (ds > behind) & (ds < ahead)).any()
