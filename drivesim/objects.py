"""The objects around the car as a perception stack's object list gives them:
:class:`ObjectList` (``observe_objects``).

Rays see a small box far ahead only when one of them happens to hit it: 64 rays over 240
degrees are 2.7 m apart at 42 m, so a box 1.6 m wide can stay unseen until about 25 m, too
late to steer round it at speed. A real car's perception fuses its cameras, radar and lidar
into a list of tracked objects with their places and speeds, and its planner reads them in
the road's frame (along the road, and across it from the centreline, as the map gives it).
This reading is that list: the ``observe_objects`` nearest boxes and traffic cars, each as

| reading | meaning | range |
|---|---|---|
| 0 | what it is: 0 nothing (an empty slot), 2/3 a box, 1 a car (``ray_hit_info``'s scale) | [0, 1] |
| 1 | the gap along the road from the car's centre to its nearer end / the list's reach: + ahead, - behind, 0 alongside (1 in an empty slot) | [-1, 1] |
| 2 | its left edge across the road, from the centreline / half the road's width (+ = left) | [-1, 1] |
| 3 | its right edge, likewise | [-1, 1] |
| 4 | its speed along the road / 50 m/s (0 for a box) | [-1, 1] |

``observe_route``'s first reading is the car's own place in the same frame. The slots are in
order of the gap's size, nearest first. An object is listed when its gap is within the list's
reach ahead (``object_range``, by default ``ray_range``: a radar may see farther than the rays)
or ``BEHIND`` metres behind, and a wall does not hide its centre from the car's (other objects
do not hide one another: a perception stack tracks what it has seen).
The episode's ``sensor_noise`` (metres) blurs the gap and the place across the road, and an
object is missed at a step with the ``sensor_dropout`` probability, as a ray is. A box is
tracked: it does not move, so a tracker's estimate of it is the mean of its readings so far,
and its error is the mean of the errors drawn at the steps it was read (sigma / sqrt(n) after n
readings; an episode's tracks start afresh at ``reset``). A memoryless policy reading a fresh draw
each step cannot tell which side of the centreline a box under decimetres of noise stands on;
a perception stack can. A car moves, and its readings are drawn afresh at every step.
"""

from __future__ import annotations

import math

import numpy as np

from .sensors import RaySensor
from .tracks import Track

__all__ = ["ObjectList", "OBJECT_DIMS", "BEHIND", "KIND_BOX", "KIND_CAR"]

#: readings per listed object
OBJECT_DIMS = 5
#: objects this far behind the car (gap, metres) are still listed: a car being passed
BEHIND = 15.0
#: reading 0 of a box and of a car (``ray_hit_info``'s hit kinds / 3)
KIND_BOX, KIND_CAR = 2.0 / 3.0, 1.0
_SPEED_SCALE = 50.0  # the car's top speed, as the other speed readings


class ObjectList:
    """The object readings of one world: its boxes (static, measured once) and its traffic
    (read from the fleet at every step)."""

    def __init__(self, track: Track, obstacles, sensor: RaySensor, count: int, car_length: float, car_width: float,
                 reach: float = 0.0):
        self.count = count
        self.range = reach or sensor.ray_range  # how far ahead it lists objects (``object_range``; 0: the rays')
        self._L = L = track.length
        self._hw = track.half_width
        self._track = track
        self._sensor = sensor
        self._car_half = (car_length / 2, car_width / 2)
        boxes = []  # (s of the rear end, length along the road, left edge, right edge, x, y)
        for ob in obstacles:
            ss, ls = [], []
            for cx, cy in ob.corners():
                _, sc, lc = track.project(cx, cy)
                ss.append(sc)
                ls.append(lc)
            ss = np.unwrap(np.array(ss) * (2 * np.pi / L)) * (L / (2 * np.pi))
            boxes.append((float(ss.min()) % L, float(ss.max() - ss.min()), max(ls), min(ls), ob.x, ob.y))
        self._boxes = boxes
        self.reset()

    def reset(self) -> None:
        """Forget the boxes' tracks (a new episode)."""
        self._box_error = np.zeros((len(self._boxes), 2))  # the mean (gap, across) error of each box's readings
        self._box_reads = np.zeros(len(self._boxes), np.int64)

    def readings(self, s: float, x: float, y: float, fleet=None, rng: np.random.Generator | None = None,
                 noise: float = 0.0, dropout: float = 0.0) -> np.ndarray:
        """The readings for a car at ``(x, y)``, ``s`` m along the centreline, among ``fleet``'s
        cars (or none); ``rng`` draws the noise and dropout when either is > 0."""
        L, hw, r = self._L, self._hw, self.range
        found = []  # (gap, kind, left, right, speed, x, y, box index or -1)
        for k, (s_rear, length, left, right, bx, by) in enumerate(self._boxes):
            found.append((_gap(s_rear - s, length, L), KIND_BOX, left, right, 0.0, bx, by, k))
        if fleet is not None and fleet.n:
            half_len, half_wid = self._car_half
            cs, off, speed = fleet.s, fleet.offset, fleet.speed
            for i in range(fleet.n):
                cx, cy, _ = self._track.point_at(float(cs[i]), float(off[i]))
                found.append((_gap(float(cs[i]) - half_len - s, 2 * half_len, L), KIND_CAR,
                              float(off[i]) + half_wid, float(off[i]) - half_wid, float(speed[i]), cx, cy, -1))
        found = [f for f in found if -BEHIND <= f[0] <= r]
        found.sort(key=lambda f: abs(f[0]))
        out = np.zeros((self.count, OBJECT_DIMS), np.float32)
        out[:, 1] = 1.0
        k = 0
        for gap, kind, left, right, speed, ox, oy, box in found:
            if k == self.count:
                break
            if self._sensor.wall_between(x, y, ox, oy):
                continue  # round a bend, behind the wall
            if rng is not None and (noise > 0.0 or dropout > 0.0):
                missed, d_gap, d_side = rng.random() < dropout, *rng.normal(0.0, noise, 2)
                if missed:
                    continue
                if box >= 0:  # a tracked box: the running mean of its errors
                    self._box_reads[box] += 1
                    err = self._box_error[box]
                    err += (np.array((d_gap, d_side)) - err) / self._box_reads[box]
                    d_gap, d_side = err
                gap, left, right = gap + d_gap, left + d_side, right + d_side
            out[k] = (kind, gap / r, left / hw, right / hw, speed / _SPEED_SCALE)
            k += 1
        return np.clip(out, -1.0, 1.0).ravel()


def _gap(ahead: float, length: float, L: float) -> float:
    """The gap from a point to an object whose rear end is ``ahead`` m along the road from it
    (any number of laps) and which is ``length`` m long: + ahead, - behind, 0 alongside."""
    rear = (ahead + L / 2) % L - L / 2
    if rear > 0.0:
        return rear
    front = rear + length
    return front if front < 0.0 else 0.0
