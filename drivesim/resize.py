"""A track scaled about the origin with its width kept (``randomize``'s ``track_scale``):
enlarged, longer straights and wider bends; shrunk, tighter bends, down to a drivable limit.
And a track narrowed or widened about its centreline (``width_scale``): below 1 a tighter road, above 1
room to pass, as on a multi-lane road."""

from __future__ import annotations

import math

from .polyline import smoothed_curvature
from .tracks import MAX_WIDTH, Obstacle, Track, TrackError, check_edges

__all__ = ["scaled", "shrunk", "narrowed", "widened", "SHRINK_MARGIN"]

#: a shrunk track's sharpest bend keeps this much radius beyond half the road's width, metres
SHRINK_MARGIN = 2.0


def scaled(track: Track, scale: float) -> Track:
    """``track`` enlarged ``scale`` times about the origin, its width kept: the centreline, the
    start pose and each obstacle's place along the track (its lateral offset and size kept).
    Enlarging keeps a valid track valid (every radius of curvature grows, the width does not);
    below 1 see :func:`shrunk`."""
    if scale == 1.0:
        return track
    if scale < 1.0:
        return shrunk(track, scale)
    start = None
    if track.start is not None:
        x, y, h = track.start
        start = (x * scale, y * scale, h)
    obstacles = []
    for ob in track.obstacles:
        _, s, lat = track.project(ob.x, ob.y)
        x, y, _ = _scaled_point(track, scale, s, lat)
        obstacles.append(Obstacle(x, y, ob.length, ob.width, ob.angle))  # headings do not change
    return Track(track.name, track.width, track.centerline * scale, track.control_points * scale, tuple(obstacles),
                 start, track.description, track.source, track.traffic)


def shrunk(track: Track, scale: float) -> Track:
    """``track`` shrunk ``scale`` (< 1) times about the origin, its width kept: tighter bends and
    shorter straights (a generated track's 12 m bends become hairpins). Shrinking can make a
    track invalid, so the scale is raised until its sharpest bend keeps :data:`SHRINK_MARGIN`
    beyond half the width, and the result is validated as any track is (``Track.from_points``:
    the walls may not cross); a track that fails, or that has its own obstacles, start pose or
    traffic (placed for its size), is kept as it is. ``info["randomization"]["length"]`` says
    which length was driven."""
    if track.obstacles or track.start is not None or track.traffic:
        return track
    sharpest = float(smoothed_curvature(track.centerline, absolute=True).max())  # as Track's own check measures it
    scale = max(scale, (track.half_width + SHRINK_MARGIN) * sharpest)
    if scale >= 1.0:
        return track
    try:
        return Track.from_points(track.name, track.width, track.centerline * scale, smooth=False,
                                 description=track.description, source=track.source,
                                 min_radius=track.half_width + SHRINK_MARGIN - 0.01)
    except TrackError:
        return track


def narrowed(track: Track, scale: float, passing_lane: float) -> Track:
    """``track`` at ``scale`` times its width, but never so narrow that its start pose stops
    fitting or that any of its own obstacles leaves less than ``passing_lane`` metres free
    (:data:`drivesim.randomize.PASSING_LANE`).
    Narrowing keeps a valid track valid (the walls only move inwards), so nothing is rebuilt."""
    if scale >= 1.0:
        return track
    x, y, _ = track.start_pose
    need = abs(track.project(x, y)[2]) + 1.0  # the car's half width plus a margin
    for ob in track.obstacles:
        lats = [track.project(cx, cy)[2] for cx, cy in ob.corners()]
        need = max(need, min(passing_lane + max(lats), passing_lane - min(lats)))
    half = min(track.half_width, max(track.half_width * scale, need))
    if half >= track.half_width:
        return track
    return track.with_width(2 * half)


def widened(track: Track, scale: float) -> Track:
    """``track`` at ``scale`` (> 1) times its width about the same centreline: its boxes, start
    pose and traffic stay where they are, with more road beside them. The width grows only as far
    as the sharpest bend keeps :data:`SHRINK_MARGIN` of radius inside the half width (as a shrunk
    track's does); where two stretches of road run side by side (a switchback's legs) and the wider
    walls would cross, the extra width is halved until they do not, up to 4 times, and the track is
    kept as it is if they still do. ``info["randomization"]["width"]`` says which width was driven."""
    if scale <= 1.0:
        return track
    sharpest = float(smoothed_curvature(track.centerline, absolute=True).max())  # as Track's own check measures it
    half = min(track.half_width * scale, 1.0 / max(sharpest, 1e-12) - SHRINK_MARGIN, MAX_WIDTH / 2)
    for _ in range(5):
        if half <= track.half_width:
            break
        wide = track.with_width(2 * half)
        try:
            check_edges(track.source or track.name, wide)
        except TrackError:
            half = (half + track.half_width) / 2
            continue
        return wide
    return track


def _scaled_point(track: Track, scale: float, s: float, lat: float) -> tuple[float, float, float]:
    """The point ``lat`` metres beside arc length ``s * scale`` of ``track`` enlarged ``scale``
    times (scaling moves the centreline point, not its heading)."""
    x, y, h = track.point_at(s, 0.0)
    n = (-math.sin(h), math.cos(h))
    return x * scale + lat * n[0], y * scale + lat * n[1], h
