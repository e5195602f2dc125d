"""The static world of a drivesim env: the track with its settings applied, the walls and
obstacles as pymunk shapes, the query-only copy that rays are cast in, and the contact count.

- :func:`resolve_track`: the track an env drives (its ``track`` setting loaded, or a given
  one), with the ``obstacles`` and ``start`` settings applied and checked; errors name the key.
- :class:`World`: built once per track (at every reset for ``RandomTrack-v0``). ``space`` is
  the physics space (walls and obstacles as static shapes, the cars added by the env);
  ``ray_space`` a query-only copy indexed by a spatial hash (see :mod:`drivesim.sensors`);
  ``contacts`` counts the cars' contacts with walls and obstacles.

The walls are segments of radius :data:`WALL_RADIUS` whose inner surface lies exactly on the
track edge, simplified to within 2 cm; with pymunk's cffi binding (:mod:`drivesim.chipmunk`)
the shapes are configured by direct Chipmunk calls, and the query copy holds bare Chipmunk
shapes (no Python objects: a tenth of the cost to build), freed with it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import weakref
from typing import Any

import numpy as np
import pymunk

from .car import CAT_OBSTACLE, CAT_WALL, COLL_CAR, COLL_STATIC, COLL_TRAFFIC, CarParams
from .chipmunk import AVAILABLE as _RAW, ffi as _ffi, lib as _lib
from .config import EnvConfig, EnvConfigError
from .polyline import simplify_closed
from .tracks import Track, TrackError, check_start, load_track, parse_obstacles, parse_start
from .traffic import TrafficCar, TrafficError, parse_traffic

__all__ = ["World", "QuerySpace", "Contacts", "WALL_RADIUS", "TrackSettingError", "resolve_track", "resolve_traffic",
           "CONTACT_KINDS"]

#: what a collision was with (``info["collisions_by"]``): ``off_track`` is an escape from the corridor
CONTACT_KINDS = ("wall", "obstacle", "car", "off_track")

#: wall segments are this thick (their inner surface lies exactly on the track edge), metres
WALL_RADIUS = 0.5
#: the walls' and obstacles' material (every static shape's friction and elasticity)
STATIC_FRICTION, STATIC_ELASTICITY = 0.5, 0.2


class TrackSettingError(EnvConfigError, TrackError):
    """A ``track``, ``obstacles`` or ``start`` setting that does not make a valid track (also
    a :class:`drivesim.TrackError`); the message is the track check's own."""


def resolve_track(config: EnvConfig, track: Track | None = None) -> Track:
    """The track that an env with ``config`` drives: ``track`` if given (a generated one),
    else ``config.track`` loaded (``"oval"`` when None); with ``config.obstacles`` added and
    ``config.start`` set, both checked against the track. Raises :class:`TrackSettingError`
    naming the setting."""
    if track is None:
        with _naming(config, "track"):
            track = load_track(config.track if config.track is not None else "oval")
    extra = []
    if config.obstacles:
        with _naming(config, "obstacles"):
            extra = parse_obstacles(config.obstacles, track, "obstacles (env keyword)")
        track = track.with_obstacles(extra)
    if config.start is not None:
        with _naming(config, "start"):
            track = dataclasses.replace(track)
            track.start = parse_start("start (env keyword)", config.start)
    if config.start is not None or extra:
        src = "start (env keyword)" if config.start is not None else "obstacles (env keyword)"
        try:
            check_start(src, track)
        except TrackError as err:  # the pose is off the track, or an obstacle stands on it
            key = "obstacles" if str(err).startswith(f"{src}: obstacles[") else "start"
            raise TrackSettingError(key, getattr(config, key), str(err).split(": ", 1)[-1], str(err)) from None
    return track


def resolve_traffic(config: EnvConfig, track: Track, start_pose: tuple[float, float, float] | None = None,
                    params: CarParams | None = None) -> list[TrafficCar]:
    """The traffic cars of an env: ``config.traffic`` if set (``None``: the track file's),
    placed on ``track``. Raises :class:`drivesim.config.EnvConfigError` with key ``"traffic"``,
    the message naming the car and its key (``traffic[2].offset: ...``)."""
    spec = config.traffic if config.traffic is not None else track.traffic
    if not spec:
        return []
    p = params or CarParams()
    try:
        return parse_traffic(list(spec) if isinstance(spec, tuple) else spec, track, "traffic (env keyword)"
                             if config.traffic is not None else track.source or track.name,
                             car_length=p.length, car_width=p.width, start_pose=start_pose)
    except TrafficError as err:
        raise EnvConfigError("traffic", config.traffic, str(err).split(": ", 1)[-1], f"drivesim: {err}") from None


@contextlib.contextmanager
def _naming(config: EnvConfig, key: str):
    """Re-raise a TrackError as a TrackSettingError naming ``key`` (the message unchanged)."""
    try:
        yield
    except TrackError as err:
        raise TrackSettingError(key, getattr(config, key), str(err).split(": ", 1)[-1], str(err)) from None


class Contacts:
    """The car's contacts with walls and obstacles, counted by the physics space's collision
    callbacks: ``touching`` (shapes touched now) and ``new`` (contacts begun since the env last
    cleared it: a collision is the car going from touching nothing to touching something).

    ``new_by`` splits ``new`` by what the first contact was with (``wall``, ``obstacle``,
    ``car``: a traffic car). One car today; with several cars, one of these per car, found
    from the arbiter's car shape.
    """

    __slots__ = ("touching", "new", "new_by")

    def __init__(self) -> None:
        self.touching = 0
        self.new = 0
        self.new_by = dict.fromkeys(CONTACT_KINDS, 0)

    def clear(self) -> None:
        """Forget the contacts begun so far (``touching`` stays): ``new_by`` is only touched when
        ``new`` says a contact began (the step of an env without contacts costs what it did)."""
        if self.new:
            self.new = 0
            self.new_by = dict.fromkeys(CONTACT_KINDS, 0)

    def begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self.touching == 0:
            self.new += 1
            self.new_by[_kind(arbiter)] += 1
        self.touching += 1

    def separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self.touching > 0:
            self.touching -= 1


def _kind(arbiter: pymunk.Arbiter) -> str:
    a, b = arbiter.shapes
    other = b if a.collision_type == COLL_CAR else a
    if other.collision_type == COLL_TRAFFIC:
        return "car"
    return "obstacle" if other.filter.categories & CAT_OBSTACLE else "wall"


class QuerySpace:
    """A pymunk space holding static copies of the walls and obstacles, for ray queries only
    (nothing is ever stepped in it). With pymunk's cffi binding the shapes are plain Chipmunk
    shapes (no Python objects: a tenth of the cost to build), freed with this object."""

    def __init__(self, segments, radius, polys, cell, count):
        self.space = space = pymunk.Space()
        space.use_spatial_hash(cell, count)
        self._raw = []
        if _RAW:
            cs = space._space
            body = space.static_body._body
            cw = _ffi.new("cpShapeFilter *", (0, CAT_WALL, 0xFFFFFFFF))[0]
            co = _ffi.new("cpShapeFilter *", (0, CAT_OBSTACLE, 0xFFFFFFFF))[0]
            for a, b in segments:
                sh = _lib.cpSegmentShapeNew(body, a, b, radius)
                _lib.cpShapeSetFilter(sh, cw)
                _lib.cpSpaceAddShape(cs, sh)
                self._raw.append(sh)
            for corners in polys:
                sh = _lib.cpPolyShapeNewRaw(body, len(corners), corners, 0.0)
                _lib.cpShapeSetFilter(sh, co)
                _lib.cpSpaceAddShape(cs, sh)
                self._raw.append(sh)
        else:  # pragma: no cover
            rb = space.static_body
            shapes = [pymunk.Segment(rb, a, b, radius) for a, b in segments] + [pymunk.Poly(rb, c) for c in polys]
            for k, sh in enumerate(shapes):
                sh.filter = pymunk.ShapeFilter(categories=CAT_WALL if k < len(segments) else CAT_OBSTACLE)
            space.add(*shapes)
            self._shapes = shapes

    def __del__(self):
        try:
            _free_bare_shapes(self._raw)
            self._raw = []
        except Exception:  # pragma: no cover (interpreter shutdown)
            pass


class World:
    """The static world on ``track`` (already resolved: see :func:`resolve_track`).

    Attributes: ``track``, ``obstacles`` (every box, the track file's and the settings'),
    ``space`` (physics), ``ray_space`` (:class:`QuerySpace`), ``contacts``
    (:class:`Contacts`), ``bounds`` (the track's extent plus 10 m: beyond is "lost") and
    ``corridor`` (how far from the centreline a car may be before it has left the track).
    """

    def __init__(self, track: Track):
        self.track = track
        self.obstacles = list(track.obstacles)
        space = pymunk.Space()
        space.iterations = 10
        static = space.static_body
        left, right = track.edges(track.half_width + WALL_RADIUS)
        left, right = simplify_closed(left, 0.02), simplify_closed(right, 0.02)
        segments = []
        for edge in (left, right):
            nxt = np.roll(edge, -1, axis=0)
            for a, b in zip(edge.tolist(), nxt.tolist()):
                segments.append((tuple(a), tuple(b)))
        polys = [[tuple(p) for p in ob.corners().tolist()] for ob in self.obstacles]
        if _RAW:  # the walls as bare Chipmunk shapes (see _add_bare_walls), added before the obstacles as ever
            self.wall_stand_in = _add_bare_walls(space, segments)
            shapes = [pymunk.Poly(static, corners) for corners in polys]
            _configure_static(shapes, 0)
        else:  # pragma: no cover
            shapes = [pymunk.Segment(static, a, b, WALL_RADIUS) for a, b in segments]
            shapes += [pymunk.Poly(static, corners) for corners in polys]
            _configure_static(shapes, len(segments))
        space.add(*shapes)
        # rays are cast in a query-only copy of the static world, indexed by a spatial hash
        # (see drivesim.sensors); the physics space keeps its bounding-box tree (cheap steps)
        self.ray_space = QuerySpace(segments, WALL_RADIUS, polys, 4.0, max(1000, 4 * (len(segments) + len(polys))))
        self.segments, self.polys = segments, polys  # the shapes' data (drivesim._batch packs them)
        self.obstacle_shapes = shapes[len(shapes) - len(polys):]
        self.contacts = Contacts()
        space.on_collision(COLL_CAR, COLL_STATIC, begin=self.contacts.begin, separate=self.contacts.separate)
        space.on_collision(COLL_CAR, COLL_TRAFFIC, begin=self.contacts.begin, separate=self.contacts.separate)
        self.space = space
        self.bounds = track.bounds(margin=10.0)
        self.corridor = track.half_width + 2.0


def _add_bare_walls(space: pymunk.Space, segments: list) -> pymunk.Segment:
    """Add the wall ``segments`` to ``space`` as bare Chipmunk shapes, with the settings of
    :func:`_configure_static` and in the same order, so the same physics: building a pymunk
    ``Segment`` object for each of a track's ~450 walls was most of a new world's cost (at every
    reset of ``RandomTrack-v0``). They are freed when ``space`` is.

    Returns their stand-in: one pymunk ``Segment`` with the same settings, outside the space,
    that every wall's user data points to, so that pymunk, asked for a wall (``arbiter.shapes``
    in the contact callbacks, a query's ``shape``), gets a pymunk shape with the wall's
    collision type, filter, friction and elasticity. Its endpoints are not the wall's."""
    body = space.static_body
    stand_in = pymunk.Segment(body, (0.0, 0.0), (1.0, 0.0), WALL_RADIUS)
    _configure_static([stand_in], 1)
    cs, cbody, handle = space._space, body._body, stand_in._h
    wall_filter = _lib.cpShapeGetFilter(stand_in._shape)
    new, add = _lib.cpSegmentShapeNew, _lib.cpSpaceAddShape
    friction, elasticity, kind = _lib.cpShapeSetFriction, _lib.cpShapeSetElasticity, _lib.cpShapeSetCollisionType
    set_filter, set_data = _lib.cpShapeSetFilter, _lib.cpShapeSetUserData
    walls = []
    for a, b in segments:
        sh = new(cbody, a, b, WALL_RADIUS)
        friction(sh, STATIC_FRICTION)
        elasticity(sh, STATIC_ELASTICITY)
        kind(sh, COLL_STATIC)
        set_filter(sh, wall_filter)
        set_data(sh, handle)
        add(cs, sh)
        walls.append(sh)
    # before pymunk frees the space itself; the stand-in, which their user data points to, lives until then
    weakref.finalize(space, _free_bare_shapes, walls, stand_in)
    return stand_in


def _free_bare_shapes(shapes: list, *keep_alive: Any) -> None:
    """Remove ``shapes`` (bare Chipmunk shapes) from their space, if any, and free them
    (``keep_alive``: objects to hold until then)."""
    remove, space_of, free = _lib.cpSpaceRemoveShape, _lib.cpShapeGetSpace, _lib.cpShapeFree
    for sh in shapes:
        sp = space_of(sh)
        if sp != _ffi.NULL:
            remove(sp, sh)
        free(sh)


def _configure_static(shapes: list, n_walls: int) -> None:
    """STATIC_FRICTION, STATIC_ELASTICITY, the static collision type, and the wall filter for the first
    ``n_walls`` shapes (the obstacle filter for the rest)."""
    if _RAW:  # the same settings as the properties below, without their Python overhead
        cw = _ffi.new("cpShapeFilter *", (0, CAT_WALL, 0xFFFFFFFF))[0]
        co = _ffi.new("cpShapeFilter *", (0, CAT_OBSTACLE, 0xFFFFFFFF))[0]
        for k, sh in enumerate(shapes):
            cs = sh._shape
            _lib.cpShapeSetFriction(cs, STATIC_FRICTION)
            _lib.cpShapeSetElasticity(cs, STATIC_ELASTICITY)
            _lib.cpShapeSetCollisionType(cs, COLL_STATIC)
            _lib.cpShapeSetFilter(cs, cw if k < n_walls else co)
    else:  # pragma: no cover
        wall_filter = pymunk.ShapeFilter(categories=CAT_WALL)
        ob_filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE)
        for k, sh in enumerate(shapes):
            sh.friction = STATIC_FRICTION
            sh.elasticity = STATIC_ELASTICITY
            sh.collision_type = COLL_STATIC
            sh.filter = wall_filter if k < n_walls else ob_filter
