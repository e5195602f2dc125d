"""The batched env's fast path: every plain sub-env's policy step in a few compiled calls.

:class:`BatchCore` keeps the per-sub-env episode state in preallocated arrays (controls,
tyre constants, progress, laps, collisions, the observations) and steps the sub-envs listed
as *fast* with the kernels of :mod:`drivesim._batch_kernels`: the physics sub-steps of every
car (each in its own pymunk space: Chipmunk's contact order and rounding stay those of a lone
env, which is what keeps the trajectories bitwise equal), every ray, the clearance, progress,
reward, episode end and observation. The per-sub-env Python left per step is reading the
contact counters that Chipmunk's callbacks update.

A sub-env is fast for an episode when it has no traffic, no ray hit info, no motion or grip
readings and no rendering (the settings drawn at its reset decide; an actuator delay and
sensor noise or dropout go through the env's own ``_delay`` and ``_noisy``, with its random
stream); the others are
stepped by ``DriveEnv.step`` itself. The rare cases the kernels leave to the
env (a non-finite state, a car off the track, a projection that lost its segment, a tie in
the nearest-wall query) are finished by the env's own code for that sub-env: its state is
written back to its objects (:meth:`BatchCore.push`), ``DriveEnv._finish_step`` runs, and the
state is read again (:meth:`BatchCore.pull`). Between those, a fast sub-env's Python objects
(its ``progress``, ``steps``, ``collisions``, the car's steering) are not kept up to date:
the batched env owns its episode.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from . import _batch_kernels as K
from ._fleet_kernels import C_STEER, C_STEER_CMD, C_THROTTLE, N_CTRL, N_CONSTS
from .car import tyre_constants
from .chipmunk import BATCH_AVAILABLE, ffi, lib
from .config import extra_readings
from .world import CONTACT_KINDS, WALL_RADIUS

__all__ = ["BatchCore", "FAST_PATH_AVAILABLE", "pack_geometry", "is_fast"]

#: the compiled path needs pymunk's cffi binding and 64-bit pointers
FAST_PATH_AVAILABLE = BATCH_AVAILABLE and sys.maxsize > 2**32
GRID_CELL = 4.0  # m, the grid cell of the rays and the nearest-wall query
GRID_PAD = 0.01  # m: every shape is in each cell within this of its bounding box
_KIND = {k: j for j, k in enumerate(CONTACT_KINDS)}


def is_fast(env) -> bool:
    """True when this episode of ``env`` (a DriveEnv just reset) runs on the fast path."""
    cfg = env.config
    return FAST_PATH_AVAILABLE and env.fleet is None and not extra_readings(cfg) and env.render_mode is None


def _addr(cdata) -> int:
    return int(ffi.cast("uintptr_t", cdata))


def _static_transform(body) -> tuple[float, ...]:
    """Chipmunk's transform of a static body (``SetTransform`` in cpBody.c): ``a, b, c, d, tx, ty``."""
    rot = lib.cpBodyGetRotation(body)
    p = lib.cpBodyGetPosition(body)
    cog = lib.cpBodyGetCenterOfGravity(body)
    return (rot.x, rot.y, -rot.y, rot.x, p.x - (cog.x * rot.x - cog.y * rot.y), p.y - (cog.x * rot.y + cog.y * rot.x))


def _poly_planes(verts, t) -> list[list[float]]:
    """A polygon's planes as Chipmunk caches them (``SetVerts``, then ``cpPolyShapeCacheData``)
    from its vertices ``verts`` (``(x, y)`` pairs, in the shape's order): a ``[count, 0, 0, 0]``
    row, then ``[v0x, v0y, nx, ny]`` per vertex."""
    a, b, c, d, tx, ty = t
    count = len(verts)
    rows = [[float(count), 0.0, 0.0, 0.0]]
    for i in range(count):
        (ax, ay), (bx, by) = verts[(i - 1 + count) % count], verts[i]
        vx, vy = by - ay, -(bx - ax)  # cpvrperp(cpvsub(b, a))
        inv = 1.0 / (math.sqrt(vx * vx + vy * vy) + sys.float_info.min)
        nx, ny = vx * inv, vy * inv
        rows.append([a * bx + c * by + tx, b * bx + d * by + ty, a * nx + c * ny, b * nx + d * ny])
    return rows


def _segment_rows(segments, radius: float, t) -> np.ndarray:
    """The wall segments as Chipmunk caches them: ``[ax, ay, bx, by, nx, ny, r]`` rows (the
    normal ``cpvrperp(cpvnormalize(b - a))`` of ``cpSegmentShapeInit``, then the body's transform)."""
    a, b, c, d, tx, ty = t
    ends = np.array(segments, dtype=np.float64).reshape(-1, 4)
    ax, ay, bx, by = ends.T
    dx, dy = bx - ax, by - ay
    inv = 1.0 / (np.sqrt(dx * dx + dy * dy) + sys.float_info.min)
    ux, uy = dx * inv, dy * inv
    nx, ny = uy, -ux
    return np.column_stack([a * ax + c * ay + tx, b * ax + d * ay + ty, a * bx + c * by + tx, b * bx + d * by + ty,
                            a * nx + c * ny, b * nx + d * ny, np.full(len(ends), float(radius))])


def _grid(lo: np.ndarray, hi: np.ndarray, ids: np.ndarray):
    """A uniform grid of boxes ``lo``-``hi`` (one per item of ``ids``): ``(origin, ncx, ncy,
    starts, items)`` with each item in every cell its box overlaps (CSR by cell)."""
    origin = lo.min(axis=0) - GRID_CELL
    ncx, ncy = (np.ceil((hi.max(axis=0) - origin) / GRID_CELL).astype(np.int64) + 2).tolist()
    c0 = np.floor((lo - origin) / GRID_CELL).astype(np.int64)
    c1 = np.floor((hi - origin) / GRID_CELL).astype(np.int64)
    wx, wy = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
    count = wx * wy
    which = np.repeat(np.arange(len(ids)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    cell = (c0[which, 1] + local // wx[which]) * ncx + c0[which, 0] + local % wx[which]
    order = np.argsort(cell, kind="stable")
    starts = np.searchsorted(cell[order], np.arange(ncx * ncy + 1))
    return origin, ncx, ncy, starts, ids[which[order]]


def pack_geometry(env) -> np.ndarray:
    """One sub-env's static world and centreline as one float row (the ``H_*`` header of
    :mod:`drivesim._batch_kernels`): the wall segments and the query space's polygons (for the
    rays) as Chipmunk caches them, the physics space's polygons (for the nearest wall: built by
    ``cpPolyShapeNew``, whose hull may order the corners otherwise), a uniform grid of them all,
    and the track's centreline."""
    world, track = env.world, env.track
    t_query = _static_transform(world.ray_space.space.static_body._body)
    t_phys = _static_transform(world.space.static_body._body)
    seg = _segment_rows(world.segments, WALL_RADIUS, t_query)
    polys_q = [_poly_planes(corners, t_query) for corners in world.polys]
    polys_p = [_poly_planes([tuple(v) for v in sh.get_vertices()], t_phys) for sh in world.obstacle_shapes]
    lo = np.minimum(seg[:, [0, 1]], seg[:, [2, 3]]) - seg[:, [6]]
    hi = np.maximum(seg[:, [0, 1]], seg[:, [2, 3]]) + seg[:, [6]]
    if polys_q:
        corners = [np.array(rows[1:])[:, :2] for rows in polys_q]
        lo = np.vstack([lo] + [v.min(axis=0) for v in corners])
        hi = np.vstack([hi] + [v.max(axis=0) for v in corners])
    ids = np.concatenate([np.arange(len(seg)), -1 - np.arange(len(polys_q))])
    origin, ncx, ncy, starts, items = _grid(lo - GRID_PAD, hi + GRID_PAD, ids)
    trk = np.column_stack([track.centerline, track.tangents, track.seg_len, track.cum_s[:-1], track.headings])
    tables = []
    for polys in (polys_q, polys_p):
        sizes = [len(rows) * K.PLANE_W for rows in polys]
        tables.append((np.cumsum([0] + sizes[:-1]).astype(np.float64) if polys else np.zeros(0),
                       np.array([v for rows in polys for v in rows], dtype=np.float64).ravel()))
    blocks = [seg.ravel(), tables[0][0], tables[0][1], tables[1][0], tables[1][1], starts.astype(np.float64),
              items.astype(np.float64), trk.ravel()]
    pos = np.cumsum([K.N_HEADER] + [blk.size for blk in blocks])
    seg_at, tq_at, bq_at, tp_at, bp_at, cells_at, items_at, trk_at = pos[:-1].tolist()
    header = np.zeros(K.N_HEADER)
    header[[K.H_NSEG, K.H_NPOLY, K.H_SEG, K.H_POLYQ, K.H_POLYP, K.H_CELLS, K.H_ITEMS, K.H_OX, K.H_OY, K.H_CELL, K.H_NX,
            K.H_NY, K.H_TRK, K.H_NTRK, K.H_PAD]] = [
        len(seg), len(polys_q), seg_at, tq_at, tp_at, cells_at, items_at, origin[0], origin[1], GRID_CELL, ncx, ncy,
        trk_at, len(trk), GRID_PAD]
    packed = np.concatenate([header] + blocks)
    packed[tq_at:tq_at + len(polys_q)] += bq_at  # the polygon tables' offsets made absolute
    packed[tp_at:tp_at + len(polys_p)] += bp_at
    return packed


class BatchCore:
    """The arrays and compiled calls of the fast path over the sub-envs ``envs`` (DriveEnvs
    with one config); see the module. ``add_info`` is the vector env's ``_add_info``."""

    def __init__(self, envs: list, add_info):
        self.envs = envs
        self.add_info = add_info
        n = self.n = len(envs)
        env = envs[0]
        cfg = self.config = env.config
        self.substeps, self.dt, self.step_dt = env.substeps, env.dt, env.step_dt
        self.p = env.car_params
        self.dirs = np.array(env.sensor._dirs, dtype=np.float64).reshape(-1, 2)
        self.state = np.zeros((n + 2, 6))  # two spare rows: pymunk's arrays grow before they are full
        self.out = np.zeros((n + 2, 3))
        self.ctrl = np.zeros((n, N_CTRL))
        self.consts = np.zeros((n, N_CONSTS))
        self.geo = np.zeros((n, 1))
        self.params = np.zeros((n, K.N_PARAMS))
        self.params[:, K.P_LENGTH] = 1.0  # (a sub-env never on the fast path keeps it)
        self.prog_i = np.zeros((n, 4), dtype=np.int64)
        self.prog_f = np.zeros((n, 7))
        self.coll_by = np.zeros((n, len(CONTACT_KINDS)), dtype=np.int64)
        self.frac = np.ones((n, cfg.num_rays))
        self.clear = np.zeros(n)
        self.ties = np.zeros(n, dtype=np.bool_)
        self.hits = np.zeros(n, dtype=np.int64)
        self.touching = np.zeros(n, dtype=np.int64)
        self.flags = np.zeros(n, dtype=np.int64)
        self.fast = np.zeros(n, dtype=np.bool_)
        self.fast_idx = np.zeros(0, dtype=np.int64)
        self.friction = np.zeros(n)
        self.track_names = np.full(n, None, dtype=object)
        self.lap_times: list[list[float]] = [[] for _ in range(n)]
        self._worlds: list = [None] * n
        self._fresh: set[int] = set()
        self._delayed: list[int] = []  # fast sub-envs with an actuator delay, and with sensor noise or dropout
        self._noisy: list[int] = []
        self._hit_envs: list[int] = []
        self._rand_info: dict = {}
        self._round_time = np.array([0.0])
        self.cfg = np.zeros(8)
        self.cfg[[K.C_STEP_DT, K.C_MAX_STEPS, K.C_COLLISION_PENALTY, K.C_TIME_PENALTY, K.C_CONTACT_PENALTY, K.C_TERMINATE,
                  K.C_MAX_SPEED, K.C_MAX_STEER]] = [
            self.step_dt, cfg.max_steps, cfg.collision_penalty, cfg.time_penalty, cfg.contact_penalty,
            float(cfg.terminate_on_collision), self.p.max_speed, self.p.max_steer]
        if FAST_PATH_AVAILABLE:
            self._make_io()

    def _make_io(self) -> None:
        """pymunk batch descriptors whose float arrays are ``state`` and ``out`` (a row a sub-env:
        the kernels point ``num`` at it), and the function pointers the kernels call."""
        import pymunk.batch as pb

        get_fields = pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
        set_fields = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
        self._ints = lib.pmIntArrayNew(0)
        keep = []
        for name, buf, fields in (("get", self.state, get_fields), ("set", self.out, set_fields)):
            arr = lib.pmFloatArrayNew(0)  # its own 4 floats are replaced by the buffer (as drivesim.fleet does)
            view = ffi.from_buffer("cpFloat[]", buf)
            arr.arr, arr.max, arr.num = view, buf.size, 0
            data = ffi.new("pmBatchedData *")
            data.fields, data.floatArray, data.intArray = fields.value, arr, self._ints
            keep += [arr, view, data]
            setattr(self, f"_{name}", (arr, data))
        self._keep = keep
        self.ptrs = np.zeros(7 + 2 * self.n, dtype=np.uint64)
        self.ptrs[:7] = [_addr(ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")), _addr(self._get[1]),
                         _addr(self._get[0]) + ffi.offsetof("pmFloatArray", "num"),
                         _addr(ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")), _addr(self._set[1]),
                         _addr(self._set[0]) + ffi.offsetof("pmFloatArray", "num"), _addr(ffi.addressof(lib, "cpSpaceStep"))]

    # -- sub-env state in and out ------------------------------------------------------------
    def attach(self, i: int) -> None:
        """Sub-env ``i`` was just reset: take its new episode (world, car, progress) into the
        arrays, and decide whether it runs on the fast path."""
        env = self.envs[i]
        self.fast[i] = fast = is_fast(env)
        self.fast_idx = np.flatnonzero(self.fast)
        self._fast_list = self.fast_idx.tolist()
        self._fast_contacts = [self.envs[j].contacts for j in self._fast_list]
        fast_envs = [(j, self.envs[j]) for j in self._fast_list]
        self._delayed = [j for j, e in fast_envs if e._delayed is not None]
        self._noisy = [j for j, e in fast_envs if e._sensor_noise > 0.0 or e._sensor_dropout > 0.0]
        self.flags[i] = 0
        self.track_names[i] = env.track.name
        self.friction[i] = env.car.friction
        if self.config.randomize.active:
            self._rand_info = {}
            for j, other in enumerate(self.envs):
                self._rand_info = self.add_info(self._rand_info, {"r": dict(other.randomization)}, j)
        if not fast:
            return
        if env.world is not self._worlds[i]:
            self._set_world(i, env)
        car = env.car
        self.ptrs[7 + 2 * i] = _addr(car._cbody)
        self.ptrs[8 + 2 * i] = _addr(car._cspace)
        self.consts[i] = tyre_constants(car.p, car.friction, self.dt)
        self._fresh.add(i)
        self.pull(i)

    def _set_world(self, i: int, env) -> None:
        packed = pack_geometry(env)
        if packed.size > self.geo.shape[1]:
            grown = np.zeros((self.n, int(packed.size * 1.25) + 1))
            grown[:, : self.geo.shape[1]] = self.geo
            self.geo = grown
        self.geo[i, : packed.size] = packed
        b = env._bounds
        self.params[i] = [env.track.length, env.progress._lost, env._corridor, b[0], b[1], b[2], b[3], env._reward_per_m,
                          env._clear_max]
        self._worlds[i] = env.world

    def pull(self, i: int) -> None:
        """Sub-env ``i``'s episode state from its objects into the arrays."""
        env = self.envs[i]
        pr, car = env.progress, env.car
        self.prog_i[i] = [pr.segment, env.steps, pr.laps, env.collisions]
        self.prog_f[i, :K.F_SPEED] = [pr.s, pr.distance, pr.lap_start, pr.track_heading, env.time]
        self.ctrl[i, C_STEER] = car.steer
        self.coll_by[i] = [env.collisions_by[k] for k in CONTACT_KINDS]
        self.lap_times[i] = list(pr.lap_times)

    def push(self, i: int) -> None:
        """The arrays' episode state of sub-env ``i`` back into its objects (before its own code runs)."""
        env = self.envs[i]
        pr, car = env.progress, env.car
        pr.segment, env.steps, pr.laps, env.collisions = (int(v) for v in self.prog_i[i])
        pr.s, pr.distance, pr.lap_start, pr.track_heading, env.time = (float(v) for v in self.prog_f[i, :K.F_SPEED])
        car.steer = float(self.ctrl[i, C_STEER])
        car.steer_cmd, car.throttle = float(self.ctrl[i, C_STEER_CMD]), float(self.ctrl[i, C_THROTTLE])
        env.collisions_by = {k: int(v) for k, v in zip(CONTACT_KINDS, self.coll_by[i])}
        pr.lap_times = list(self.lap_times[i])

    # -- the step ----------------------------------------------------------------------------
    def step(self, controls: np.ndarray, obs: np.ndarray, rewards: np.ndarray, term: np.ndarray, trunc: np.ndarray):
        """One policy step of every fast sub-env (``controls`` (n, 2) clipped, finite): writes
        their rows of ``obs``, ``rewards``, ``term``, ``trunc``; returns the sub-envs whose step
        the env's own code finished, with their ``(obs, reward, terminated, truncated, info)``."""
        idx = self.fast_idx
        envs = self.envs
        for i in self._hit_envs:  # DriveEnv.step clears the contacts begun in the last step
            envs[i].contacts.clear()
        ctrl, hits, touching, flags = self.ctrl, self.hits, self.touching, self.flags
        for i in self._delayed:  # action_delay: the controls given that many steps ago
            controls[i] = envs[i]._delay(float(controls[i, 0]), float(controls[i, 1]))
        K.physics(idx, controls, self.substeps, self.dt, self.ptrs, self.state, self.out, self.consts, ctrl)
        if self._fresh:
            for i in self._fresh:  # what pymunk's Space.step does after its first step of an episode
                space = envs[i].space
                space._removed_shapes.clear()
                space._bodies_to_check.clear()
                envs[i].car._fresh = False
            self._fresh.clear()
        contacts = self._fast_contacts
        new = [c.new for c in contacts]
        hits[idx] = new
        self._hit_envs = [i for i, h in zip(self._fast_list, new) if h] if any(new) else []
        if self.config.contact_penalty:
            touching[idx] = [c.touching for c in contacts]
        K.cast_rays(idx, self.state, self.dirs, self.config.ray_range, self.geo, self.frac)
        n_flagged, n_laps = K.step_tail(idx, self.state, self.geo, self.params, self.cfg, self.prog_i, self.prog_f, hits,
                                        touching, self.frac, ctrl, obs, rewards, term, trunc, flags)
        for i in self._noisy:  # sensor noise and dropout, drawn as DriveEnv._observe draws them
            if not flags[i]:
                self.frac[i] = envs[i]._noisy(self.frac[i].copy())
                obs[i, : self.frac.shape[1]] = self.frac[i]
        if K.clearance(idx, self.state, self.geo, self.params, self.p.length, self.p.width, self.clear, self.ties, hits,
                       flags):
            for i in np.flatnonzero(self.ties).tolist():  # Chipmunk's tree order decides an exact tie
                st = self.state[i]
                self.clear[i] = envs[i]._clearance(st[1], st[2], st[0])
        for i in self._hit_envs:
            if not flags[i]:
                for kind, k in envs[i].contacts.new_by.items():
                    self.coll_by[i, _KIND[kind]] += k
        if n_laps:
            for i in np.flatnonzero(self.prog_f[:, K.F_LAP_DONE] >= 0.0).tolist():
                if self.fast[i] and not flags[i]:
                    self.lap_times[i] = self.lap_times[i] + [round(float(self.prog_f[i, K.F_LAP_DONE]), 6)]
                    self.prog_f[i, K.F_LAP_DONE] = -1.0
        flagged = np.flatnonzero(flags).tolist() if n_flagged else []
        done = {}
        for i in flagged:
            self.push(i)
            ang, x, y, vx, vy = (float(v) for v in self.state[i, :5])
            done[i] = envs[i]._finish_step(x, y, ang, vx * math.cos(ang) + vy * math.sin(ang))
            self.pull(i)
        return done

    # -- infos -------------------------------------------------------------------------------
    def _rounded_times(self, steps: np.ndarray) -> np.ndarray:
        """``round(k * step_dt, 6)`` (the info's ``time``) for every ``k`` in ``steps``, from a table."""
        top = int(steps.max(initial=0))
        if top >= len(self._round_time):
            k = np.arange(max(2 * top + 1, 64))
            self._round_time = np.array([round(v * self.step_dt, 6) for v in k.tolist()])
        return self._round_time[steps]

    def infos(self) -> dict:
        """Every sub-env's ``info`` from the arrays, batched as ``SyncVectorEnv`` batches them
        (the fast sub-envs' entries are right; the caller overwrites the others')."""
        n = self.n
        pi, pf = self.prog_i, self.prog_f
        times = self._rounded_times(pi[:, K.I_STEPS])
        lap_time = times.copy()
        for i in np.flatnonzero(pf[:, K.F_LAP_START] != 0.0).tolist():
            lap_time[i] = round(float(pf[i, K.F_TIME] - pf[i, K.F_LAP_START]), 6)
        laps = pi[:, K.I_LAPS].copy()
        lap_progress = np.maximum(np.minimum(pf[:, K.F_DISTANCE] / self.params[:, K.P_LENGTH] - laps, 1.0), 0.0)
        lap_times = np.full(n, None, dtype=object)
        lap_times[:] = [list(t) for t in self.lap_times]
        masks = iter(np.ones((len(CONTACT_KINDS) + 13, n), dtype=np.bool_))  # one allocation, a row a key
        by_kind = self.coll_by.T.copy()
        by = {}
        for j, kind in enumerate(CONTACT_KINDS):
            by[kind], by[f"_{kind}"] = by_kind[j], next(masks)
        info = {"laps": laps, "lap_progress": lap_progress, "lap_time": lap_time, "lap_times": lap_times,
                "collisions": pi[:, K.I_COLLISIONS].copy(), "speed": pf[:, K.F_SPEED].copy(), "clearance": self.clear.copy(),
                "progress": pf[:, K.F_DISTANCE].copy(), "time": times, "track": self.track_names.copy(),
                "friction": self.friction.copy(), "randomization": _copy_info(self._rand_info.get("r", {})),
                "collisions_by": by}
        for key in list(info):
            info[f"_{key}"] = next(masks)
        return info

    def info_dict(self, i: int) -> dict:
        """Sub-env ``i``'s ``info`` as ``DriveEnv`` gives it (for ``final_info``)."""
        pi, pf, env = self.prog_i[i], self.prog_f[i], self.envs[i]
        length = float(self.params[i, K.P_LENGTH])
        lp = float(pf[K.F_DISTANCE]) / length - int(pi[K.I_LAPS])
        return {"laps": int(pi[K.I_LAPS]), "lap_progress": 0.0 if lp < 0.0 else (1.0 if lp > 1.0 else lp),
                "lap_time": round(float(pf[K.F_TIME]) - float(pf[K.F_LAP_START]), 6), "lap_times": list(self.lap_times[i]),
                "collisions": int(pi[K.I_COLLISIONS]), "speed": float(pf[K.F_SPEED]), "clearance": float(self.clear[i]),
                "progress": float(pf[K.F_DISTANCE]), "time": round(float(pf[K.F_TIME]), 6), "track": env.track.name,
                "friction": env.car.friction, "randomization": dict(env.randomization),
                "collisions_by": {k: int(v) for k, v in zip(CONTACT_KINDS, self.coll_by[i])}}


def _copy_info(d: dict) -> dict:
    return {k: _copy_info(v) if isinstance(v, dict) else v.copy() for k, v in d.items()}
