"""Cars on a track: a fleet of pymunk car bodies sharing the ego car's physics space, with
the ego car's tyre model and the traffic behaviour model, stepped for all cars at once.

A :class:`Fleet` is the reusable layer under traffic (and under other controllable cars):
each car is a pymunk body with the same :class:`~drivesim.car.CarParams` and tyre model as
:class:`~drivesim.car.Car`; a car is either driven by its :class:`~drivesim.traffic.Behaviour`
(IDM + MOBIL-like offset changes + pure pursuit) or ``controlled`` from outside through
:meth:`Fleet.set_controls`.

The hot path per physics sub-step is one batched read of every body's state (pymunk's batch
API, called through its cffi binding), one compiled kernel for every car's tyre forces, and
one batched write; the space is then stepped by the caller (the ego car's sub-step). The
behaviour runs once per policy step (:meth:`Fleet.decide`): drivers decide at 20 Hz, the
tyres act at the physics rate. The sensors meet the cars analytically
(:meth:`Fleet.cast_rays`: rays against oriented boxes), not through the pymunk query space.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pymunk
import pymunk.batch as pb

from . import _fleet_kernels as K
from .car import CAT_CAR, COLL_TRAFFIC, G, CarParams, car_moment, tyre_constants
from .chipmunk import BATCH_AVAILABLE as _RAW, ffi as _ffi, lib as _lib  # the batch API without its wrapper
from .traffic import TrafficCar, curve_speeds

__all__ = ["Fleet", "COLL_TRAFFIC"]

_GET = pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_SET = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY


class _BodyIO:
    """Reads ``[angle, x, y, vx, vy, w]`` of every dynamic body of a space into one numpy
    array and writes ``[vx, vy, w]`` back, each in one C call (bodies in Chipmunk's order)."""

    def __init__(self, space: pymunk.Space, capacity: int):
        layout = pb.get_body_layout(_GET)
        assert [layout[f][0] for f in (pb.BodyFields.ANGLE, pb.BodyFields.POSITION, pb.BodyFields.VELOCITY,
                                       pb.BodyFields.ANGULAR_VELOCITY)] == [0, 1, 3, 5], "pymunk batch layout changed"
        self.space = space
        self.capacity = capacity
        self.state = np.zeros((capacity, 6))
        self.out = np.zeros((capacity, 3))
        self.n = 0
        if _RAW:
            self._get_f = _lib.pmFloatArrayNew(0)
            self._get_i = _lib.pmIntArrayNew(0)
            self._set_f = _lib.pmFloatArrayNew(0)
            self._keep = (_ffi.from_buffer("cpFloat[]", self.state), _ffi.from_buffer("cpFloat[]", self.out))
            self._get_f.arr, self._get_f.max = self._keep[0], self.state.size
            self._set_f.arr, self._set_f.max = self._keep[1], self.out.size
            self._gd = _ffi.new("pmBatchedData *")
            self._gd.fields, self._gd.floatArray, self._gd.intArray = _GET.value, self._get_f, self._get_i
            self._sd = _ffi.new("pmBatchedData *")
            self._sd.fields, self._sd.floatArray, self._sd.intArray = _SET.value, self._set_f, self._get_i
            self._get_fn = _ffi.addressof(_lib, "pmSpaceBodyGetIteratorFuncBatched")
            self._set_fn = _ffi.addressof(_lib, "pmSpaceBodySetIteratorFuncBatched")
            self._cspace = space._space
        else:  # pragma: no cover
            self._buf = pb.Buffer()
            self._upd = pb.Buffer()

    def count(self) -> int:
        self.n = len(self.space.bodies)
        if self.n > self.capacity:
            raise RuntimeError(f"drivesim: {self.n} bodies in the space, the fleet's buffers hold {self.capacity}")
        return self.n

    def get(self) -> np.ndarray:
        if _RAW:
            self._get_f.num = 0
            _lib.cpSpaceEachBody(self._cspace, self._get_fn, self._gd)
        else:  # pragma: no cover
            self._buf.clear()
            pb.get_space_bodies(self.space, _GET, self._buf)
            self.state[: self.n] = np.frombuffer(self._buf.float_buf(), dtype=np.float64).reshape(-1, 6)
        return self.state

    def set(self) -> None:
        if _RAW:
            self._set_f.num = 0
            _lib.cpSpaceEachBody(self._cspace, self._set_fn, self._sd)
        else:  # pragma: no cover
            self._upd.set_float_buf(self.out[: self.n].copy())
            pb.set_space_bodies(self.space, _SET, self._upd)

    def order(self) -> list[int]:
        """Body ids in the order of the rows."""
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        return list(memoryview(buf.int_buf()).cast("P"))


class Fleet:
    """``cars`` (:class:`~drivesim.traffic.TrafficCar`) on ``track``, in ``space``.

    Call :meth:`reset` after the ego car's body is (re)made, then per policy step:
    :meth:`substep` before each physics step of the space, :meth:`sync` after the last one,
    and :meth:`decide` to choose every behaviour-driven car's controls for the next step.
    State arrays (one entry a car, SI units): ``x, y, angle, vx, vy, speed`` (signed, along
    the heading), ``s`` (arc length), ``offset`` (left of the centreline), ``steer`` (road
    wheel angle), ``steer_cmd`` and ``throttle`` in [-1, 1], ``gap`` (to the car ahead in
    its lane, m; 1e18 when none).
    """

    def __init__(self, space: pymunk.Space, track, cars: Sequence[TrafficCar], params: CarParams | None = None,
                 friction: float = 1.0, controlled: Sequence[bool] | None = None, max_others: int = 8):
        self.space = space
        self.track = track
        self.cars = list(cars)
        self.p = p = params or CarParams()
        n = self.n = len(self.cars)
        self.moment = car_moment(p)
        self.behaviour = np.array([c.behaviour_row() for c in self.cars], dtype=np.float64).reshape(n, K.N_BEHAVIOUR)
        # the packed per-car arrays of the kernels (see drivesim._fleet_kernels), with named views
        self.kin = np.zeros((n, K.N_KIN))
        self.ctrl = np.zeros((n, K.N_CTRL))
        self.lanes = np.zeros((n, K.N_LANES))
        self.lanes[:, K.L_HOME] = [c.offset for c in self.cars]
        if controlled is not None:
            self.lanes[:, K.L_CONTROLLED] = np.asarray(controlled, dtype=bool)
        for name, arr, col in (("x", self.kin, K.Q_X), ("y", self.kin, K.Q_Y), ("angle", self.kin, K.Q_ANGLE),
                               ("vx", self.kin, K.Q_VX), ("vy", self.kin, K.Q_VY), ("speed", self.kin, K.Q_SPEED),
                               ("s", self.kin, K.Q_S), ("offset", self.kin, K.Q_D), ("steer", self.ctrl, K.C_STEER),
                               ("steer_cmd", self.ctrl, K.C_STEER_CMD), ("throttle", self.ctrl, K.C_THROTTLE),
                               ("gap", self.lanes, K.L_GAP), ("lane", self.lanes, K.L_LANE)):
            setattr(self, name, arr[:, col])
        self.controlled = self.lanes[:, K.L_CONTROLLED] > 0.5
        self.seg = np.zeros(n, dtype=np.int64)
        self.rows = np.zeros(n, dtype=np.int64)
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Poly] = []
        self._io = _BodyIO(space, n + 1 + max_others)
        self._dims = np.tile([p.length / 2, p.width / 2], (n, 1))
        self._lost = track.half_width + 1.0
        # participants of the behaviour model: the cars, then up to max_others other cars
        self.max_others = max_others
        self._parts = [np.zeros((n + k, 4)) for k in range(max_others + 1)]
        for part in self._parts:
            part[:, K.P_LEN] = p.length
        self._other_seg = [0] * max_others
        self._dt = None
        self.set_friction(friction)

    # -- set-up ----------------------------------------------------------------------------
    def set_friction(self, friction: float) -> None:
        """The tyre grip multiplier of every car (and their curve speeds)."""
        self.friction = float(friction)
        self._dt = None
        track = self.track
        self._trk = np.column_stack([track.centerline, track.tangents, track.seg_len, track.cum_s[:-1],
                                     curve_speeds(track, self.p.mu * self.friction)])
        p = self.p
        half = track.half_width
        # lane geometry: cars within `band` of an offset share its lane; offsets change by
        # `lane_step`, within `max_offset` of the centreline (wide enough roads only)
        band = p.width + 1.0
        lane_step = p.width + 1.4
        max_off = half - p.width / 2 - 0.8
        geo = np.zeros(K.N_GEO)
        geo[[K.G_BAND, K.G_LANE_STEP, K.G_MAX_OFF, K.G_WHEELBASE, K.G_CG_REAR, K.G_MAX_STEER, K.G_MASS, K.G_DRAG,
             K.G_ROLL_F, K.G_MAX_DRIVE, K.G_MAX_POWER, K.G_MAX_BRAKE, K.G_WIDTH, K.G_LENGTH_TRACK]] = [
            band, lane_step, max_off, p.wheelbase, p.cg_to_rear, p.max_steer, p.mass, p.drag, p.rolling * p.mass * G,
            p.max_drive_force, p.max_power, p.max_brake_force, p.width, track.length]
        self._geo = geo

    def _prepare(self, dt: float) -> None:
        """The tyre constants for sub-steps of ``dt`` seconds, and the kernel's arguments."""
        io = self._io
        consts = np.tile(np.array(tyre_constants(self.p, self.friction, dt), dtype=np.float64), (self.n, 1))
        self._sub_args = (io.state[: io.n], io.out[: io.n], self.rows, consts, self.ctrl, dt)
        self._dt = dt

    def reset(self) -> None:
        """New bodies at the cars' start poses (no contact state carries over), at their
        start speeds, on their own offsets; then :meth:`sync` and :meth:`decide`."""
        p = self.p
        for body, shape in zip(self.bodies, self.shapes):
            self.space.remove(body, shape)
        self.bodies, self.shapes = [], []
        track = self.track
        for i, car in enumerate(self.cars):
            x, y, h = track.point_at(car.s, car.offset)
            body = pymunk.Body(p.mass, self.moment)
            body.position = (x, y)
            body.angle = h
            body.velocity = (car.speed * math.cos(h), car.speed * math.sin(h))
            shape = pymunk.Poly.create_box(body, (p.length, p.width), radius=0.0)
            shape.friction = p.wall_friction
            shape.elasticity = p.elasticity
            shape.collision_type = COLL_TRAFFIC
            shape.filter = pymunk.ShapeFilter(categories=CAT_CAR)
            self.space.add(body, shape)
            self.bodies.append(body)
            self.shapes.append(shape)
            self.seg[i] = int(np.searchsorted(track.cum_s, car.s, side="right") - 1) % len(track.centerline)
        self.refresh_rows()
        self.ctrl[:] = 0.0
        lanes = self.lanes
        lanes[:, K.L_LANE] = lanes[:, K.L_CMD] = lanes[:, K.L_HOME]
        lanes[:, K.L_COOLDOWN] = 0.0
        self._other_seg = [0] * self.max_others
        self.sync()

    def refresh_rows(self) -> None:
        """Find each car's row in the batch buffers (after any body was added or removed)."""
        self._io.count()
        where = {bid: r for r, bid in enumerate(self._io.order())}
        self.rows[:] = [where[b.id] for b in self.bodies]
        self._dt = None  # the kernel's views of the buffers change with the number of bodies

    # -- per step ----------------------------------------------------------------------------
    def set_controls(self, i: int, steer_cmd: float, throttle: float) -> None:
        """Controls of car ``i`` (in [-1, 1]) for a ``controlled`` car."""
        self.steer_cmd[i] = steer_cmd
        self.throttle[i] = throttle

    def substep(self, dt: float) -> None:
        """Every car's steering, drive, drag and tyre impulses for ``dt`` seconds (the
        caller then steps the space)."""
        if dt != self._dt:
            self._prepare(dt)
        io = self._io
        io.get()
        K.tyre_substep(*self._sub_args)
        io.set()

    def sync(self) -> None:
        """Read every car's pose and velocity after the physics steps; project it onto the
        centreline (``s``, ``offset``)."""
        K.sync_cars(self._io.get(), self.rows, self.kin, self.seg, self._trk, self._lost)

    def locate(self, k: int, x: float, y: float) -> tuple[float, float]:
        """``(s, offset)`` of another car (slot ``k`` keeps its own projection state)."""
        seg, s, d = K.project(x, y, self._other_seg[k], self._trk, self._lost)
        self._other_seg[k] = seg
        return s, d

    def decide(self, dt: float, others: Sequence[tuple[float, float, float]] = ()) -> None:
        """The behaviour model for the next ``dt`` seconds: every car that is not
        ``controlled`` gets its steering and throttle. ``others``: ``(s, offset, speed)`` of
        other cars the traffic reacts to (the ego car; see :meth:`locate`)."""
        n = self.n
        part = self._parts[len(others)]
        part[:n, :3] = self.kin[:, K.Q_S:K.Q_SPEED + 1]  # s, offset, speed
        for k, row in enumerate(others):
            part[n + k, :3] = row
        self._geo[K.G_DT] = dt
        K.decide(part, n, self.behaviour, self.lanes, self.seg, self.kin, self._trk, self._geo, self.ctrl)

    # -- sensing -----------------------------------------------------------------------------
    def cast_rays(self, x: float, y: float, heading: float, dirs: np.ndarray, ray_range: float, frac: np.ndarray,
                  hit: np.ndarray, unseen: np.ndarray | None = None) -> None:
        """Lower each ray's reading ``frac`` (fractions of ``ray_range``, walls already in)
        where a car is nearer; ``hit[k]`` gets the car's index there. ``unseen``: a mask of
        cars the rays pass through (a controlled car's own body, cars off the track)."""
        kin = self.kin
        if unseen is not None:
            kin = kin.copy()
            kin[unseen, K.Q_X] = np.inf  # beyond any ray's reach
        K.rays_vs_boxes(x, y, heading, dirs, ray_range, kin, self._dims, frac, hit)

    def nearest(self, x: float, y: float, angle: float, vx: float, vy: float) -> tuple[int, float, float]:
        """The car nearest to a car-sized box at ``(x, y, angle)`` moving at ``(vx, vy)``:
        ``(index or -1, gap m, closing speed m/s)``."""
        p = self.p
        return K.nearest_box(x, y, angle, p.length / 2, p.width / 2, vx, vy, self.kin, self._dims)

    def corners(self) -> np.ndarray:
        """Every car's corners, (n, 4, 2), counter-clockwise from the front left."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        hl, hw = self.p.length / 2, self.p.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        wx = self.x[:, None] + local[None, :, 0] * c[:, None] - local[None, :, 1] * s[:, None]
        wy = self.y[:, None] + local[None, :, 0] * s[:, None] + local[None, :, 1] * c[:, None]
        return np.stack([wx, wy], axis=2)
