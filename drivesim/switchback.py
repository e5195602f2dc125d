"""Switchback tracks: generated circuits whose hairpins come one after another.

:func:`drivesim.tracks.generate_track` draws star-shaped tracks: every bend turns the same way
round the centre, one at a time, 12 m of radius at the least. The builtin ``hairpins`` circuit
is not like that: its 7.5-14 m hairpins come in a row, left after right, with short straights
between. A driver that has only seen star-shaped tracks has never had to set up for the next
hairpin while leaving the last one. :func:`generate_switchback_track` draws such circuits:

- a serpentine of 3, 5 or 7 parallel legs (15-80 m), joined by 180-degree hairpins
  that alternate right and left (centreline radius from half the width + 2.5 m up to + 8 m);
- closed by a loop round the outside with four 90-degree corners (12-30 m radius);
- 8-12 m wide, mirrored half the time, driven either way round, rotated anywhere, and started
  on any straight.

``load_track("switchback:SEED")`` (and ``track="switchback:SEED"``) builds one;
``RandomTrack-v0``'s ``track_generator`` draws them in training. Deterministic from the seed, in
any process, and always valid (the layout keeps every wall clear of the others by design, and
the result is checked as any track is).
"""

from __future__ import annotations

import math

import numpy as np

from .tracks import Track

__all__ = ["generate_switchback_track", "HAIRPIN_MARGIN"]

#: a hairpin's centreline radius is at least half the road's width plus this, metres (the
#: builtin hairpins circuit: 7.5 m on a 10 m road)
HAIRPIN_MARGIN = 2.5
#: clear ground between the road's edges where the outer loop passes the serpentine, metres
CLEARANCE = 4.0
_STRAIGHT_STEP = 3.0  # control-point spacing on the straights, metres
_ARC_STEP = math.radians(12.0)  # and on the arcs


class _Turtle:
    """Control points along straights and circular arcs, tangent-continuous by construction."""

    def __init__(self) -> None:
        self.x, self.y, self.heading = 0.0, 0.0, math.pi / 2
        self.points: list[tuple[float, float]] = [(0.0, 0.0)]
        self.on_straight: list[bool] = [True]

    def straight(self, length: float) -> None:
        n = max(1, int(math.ceil(length / _STRAIGHT_STEP)))
        dx, dy = math.cos(self.heading) * length / n, math.sin(self.heading) * length / n
        for _ in range(n):
            self.x, self.y = self.x + dx, self.y + dy
            self.points.append((self.x, self.y))
            self.on_straight.append(True)

    def arc(self, radius: float, angle: float) -> None:
        """Turn ``angle`` radians (positive: left) on a circle of ``radius``."""
        side = 1.0 if angle > 0 else -1.0
        cx = self.x - side * radius * math.sin(self.heading)
        cy = self.y + side * radius * math.cos(self.heading)
        start = math.atan2(self.y - cy, self.x - cx)
        n = max(2, int(math.ceil(abs(angle) / _ARC_STEP)))
        for k in range(1, n + 1):
            a = start + angle * k / n
            self.points.append((cx + radius * math.cos(a), cy + radius * math.sin(a)))
            self.on_straight.append(k == n)
        self.x, self.y = self.points[-1]
        self.heading += angle


def _layout(rng: np.random.Generator) -> tuple[float, float, int, list[tuple[float, float]], list[bool]]:
    """One draw: width, hairpin radius, leg count, and the closed control polygon (the last
    point repeats the first) with a flag per point that says whether it ends a straight."""
    width = float(rng.uniform(8.0, 12.0))
    r = float(rng.uniform(width / 2 + HAIRPIN_MARGIN, width / 2 + 8.0))
    legs = int(rng.choice([3, 5, 7], p=[0.45, 0.4, 0.15]))
    corner = float(rng.uniform(12.0, 30.0))
    tops = rng.uniform(25.0, 70.0, legs // 2)  # y of the hairpin joining legs 2j and 2j+1
    bottoms = rng.uniform(-10.0, 10.0, legs // 2)  # y of the hairpin joining legs 2j+1 and 2j+2
    # the last leg climbs past every hairpin so that the outer loop clears them
    top_end = float(tops.max() + r + width + CLEARANCE + rng.uniform(0.0, 15.0))
    bottom = -corner - float(rng.uniform(5.0, 20.0))  # the outer loop's bottom straight
    left = -2 * corner - float(rng.uniform(width + CLEARANCE, 30.0))  # and its left side

    t = _Turtle()
    y_from = 0.0
    for i in range(legs):
        going_up = i % 2 == 0
        if i == legs - 1:
            y_to = top_end
        elif going_up:
            y_to = float(tops[i // 2])
        else:
            y_to = float(bottoms[i // 2])
        t.straight(abs(y_to - y_from))
        if i < legs - 1:
            t.arc(r, -math.pi if going_up else math.pi)  # right over the top, left round the bottom
        y_from = y_to
    x_end = 2 * r * (legs - 1)
    t.arc(corner, math.pi / 2)  # up the last leg, then left along the top ...
    t.straight(x_end - corner - (left + corner))
    t.arc(corner, math.pi / 2)  # ... down the left side ...
    t.straight(top_end - (bottom + corner))
    t.arc(corner, math.pi / 2)  # ... right along the bottom ...
    t.straight(-corner - (left + corner))
    t.arc(corner, math.pi / 2)  # ... and up into the first leg
    t.straight(-(bottom + corner))
    return width, r, legs, t.points, t.on_straight


def generate_switchback_track(seed: int) -> Track:
    """A random closed circuit of hairpins in a row, from ``seed`` (deterministic across
    processes). See the module docstring for what is drawn."""
    seed = int(seed)
    rng = np.random.default_rng([seed, 0x5B])  # its own stream: not the star generator's draws
    width, r, legs, points, on_straight = _layout(rng)
    pts = np.asarray(points[:-1])  # the turtle closes the loop exactly: drop the repeated start
    ends_straight = np.asarray(on_straight[:-1])
    if rng.random() < 0.5:  # mirrored: the hairpins turn the other way first
        pts[:, 0] = -pts[:, 0]
    if rng.random() < 0.5:  # driven the other way round
        pts, ends_straight = pts[::-1], ends_straight[::-1]
    theta = float(rng.uniform(0.0, 2 * math.pi))
    c, s = math.cos(theta), math.sin(theta)
    pts = pts @ np.array([[c, s], [-s, c]])
    straights = np.flatnonzero(ends_straight)
    pts = np.roll(pts, -int(rng.choice(straights)), axis=0)  # start on a straight
    pts = np.round(pts, 2)
    return Track.from_points(
        f"switchback:{seed}", width, pts, source=f"switchback:{seed}",
        description=f"switchbacks from seed {seed}: {legs} legs joined by {legs - 1} hairpins of {r:.1f} m radius, "
                    f"{width:.1f} m wide",
        min_radius=width / 2 + HAIRPIN_MARGIN - 0.5)  # the spline may round a hairpin a little tighter
