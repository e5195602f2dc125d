"""Compiled kernels of the batched env (:mod:`drivesim._batch`): one call for every sub-env.

- :func:`physics`: the policy step's physics sub-steps of every car, each in its own pymunk
  space: one batched read of each body (pymunk's batch iterator, called through its function
  pointer), the tyre model (:func:`drivesim._fleet_kernels.tyre_car`, the arithmetic of
  ``Car.substep``), one batched write, then Chipmunk's ``cpSpaceStep``: the calls that
  ``Car.substep`` makes, in the same order, without the Python around them;
- :func:`cast_rays`: every ray of every car against its own world's walls and obstacles,
  through a uniform grid, with Chipmunk's own segment-query arithmetic (``cpShapeSegmentQuery``
  for segments of radius r and for polygons, Munk2D's version), so that a reading is the
  number ``cpSpaceSegmentQueryFirst`` gives: the minimum over the shapes hit, which does not
  depend on the order they are visited in;
- :func:`clearance`: the nearest wall or obstacle (``cpSpacePointQueryNearest``'s arithmetic)
  and the outline clearance of :func:`drivesim.env.outline_clearance`; an exact tie between two
  shapes at different points (which Chipmunk breaks by its tree's order) is flagged, and that
  sub-env asks Chipmunk itself;
- :func:`progress`: ``Progress.project``/``advance``, the reward and the episode end of
  ``DriveEnv.step``; cases that are rare and need the env's own code (a non-finite state, a car
  off the track, a projection that lost its segment) are flagged and left untouched.

Conventions: every sub-env's static geometry and centreline live in one row of ``geo``
(floats; integers stored exactly), laid out by :func:`drivesim._batch.pack_geometry` (the
``H_*`` header entries). Function pointers and Chipmunk objects travel as integers: the
intrinsics below turn them into calls and stores (64-bit platforms, where a pointer and a
64-bit integer are passed alike).

Why this module is long: it holds every kernel of the fast path, which share the packed
geometry layout and call one another (numba compiles them together), and the Chipmunk ports
are kept line for line beside the C they reproduce (``cpShape.c``, ``cpPolyShape.c``) so that
they can be checked against it.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ._fleet_kernels import T_CX, T_CY, T_LEN, T_TX, T_TY, tyre_car, walk

# header of a packed geometry row (see drivesim._batch.pack_geometry)
(H_NSEG, H_NPOLY, H_SEG, H_POLYQ, H_POLYP, H_CELLS, H_ITEMS, H_OX, H_OY, H_CELL, H_NX, H_NY, H_TRK, H_NTRK,
 H_PAD) = range(15)
N_HEADER = 16
SEG_W = 7  # segment rows: ax, ay, bx, by, nx, ny, r
PLANE_W = 4  # polygon plane rows: v0x, v0y, nx, ny (after a [count, 0, 0, 0] row)
TRK_W = 7  # centreline rows: cx, cy, tx, ty, seg_len, s0, heading
# the rows' first five columns are the traffic's, so that both walk with _fleet_kernels.walk
assert (T_CX, T_CY, T_TX, T_TY, T_LEN) == (0, 1, 2, 3, 4), "centreline columns differ from the traffic's"
# per-env parameter columns (drivesim._batch.BatchCore.params)
(P_LENGTH, P_LOST, P_CORRIDOR, P_XMIN, P_YMIN, P_XMAX, P_YMAX, P_REWARD_PER_M, P_CLEAR_MAX) = range(9)
N_PARAMS = 9
NO_HIT = 2.0


@intrinsic
def _call_ptr_f64(typingctx, fn, a, x):
    """``fn(a, x)`` for a C function ``void fn(void *, double)`` at address ``fn``."""
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(64), ir.DoubleType()])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [args[1], args[2]])
        return context.get_dummy_value()
    return types.void(fn, a, x), codegen


@intrinsic
def _call_ptr_ptr(typingctx, fn, a, b):
    """``fn(a, b)`` for a C function ``void fn(void *, void *)`` at address ``fn``."""
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(64), ir.IntType(64)])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [args[1], args[2]])
        return context.get_dummy_value()
    return types.void(fn, a, b), codegen


@intrinsic
def _store_i32(typingctx, addr, value):
    """``*(int *)addr = value``."""
    def codegen(context, builder, sig, args):
        v = builder.trunc(args[1], ir.IntType(32)) if args[1].type.width > 32 else args[1]
        builder.store(v, builder.inttoptr(args[0], ir.IntType(32).as_pointer()))
        return context.get_dummy_value()
    return types.void(addr, value), codegen


@njit(cache=True)
def read_bodies(idx, ptrs, state):
    """Every listed car's ``[angle, x, y, vx, vy, w]`` into its row of ``state``.
    ``ptrs``: ``[get_fn, get_data, get_num, set_fn, set_data, set_num, step_fn]`` and then one
    ``[body, space]`` pair per sub-env (addresses)."""
    for i in idx:
        _store_i32(ptrs[2], i * 6)
        _call_ptr_ptr(ptrs[0], ptrs[7 + 2 * i], ptrs[1])


@njit(cache=True)
def physics(idx, controls, substeps, dt, ptrs, state, out, consts, ctrl):
    """The physics sub-steps of one policy step for every listed car, driven by its row of
    ``controls`` (steering, throttle); then every car's state read into ``state`` (see
    :func:`read_bodies`)."""
    for i in idx:
        ctrl[i, 1] = controls[i, 0]
        ctrl[i, 2] = controls[i, 1]
    for _ in range(substeps):
        read_bodies(idx, ptrs, state)
        for i in idx:
            tyre_car(state[i], out[i], consts[i], ctrl[i], dt)
            _store_i32(ptrs[5], i * 3)
            _call_ptr_ptr(ptrs[3], ptrs[7 + 2 * i], ptrs[4])
            _call_ptr_f64(ptrs[6], ptrs[8 + 2 * i], dt)
    read_bodies(idx, ptrs, state)


# -- rays ------------------------------------------------------------------------------------
@njit(cache=True)
def _closest_on_segment(px, py, ax, ay, bx, by):
    """Chipmunk's ``cpClosetPointOnSegment(p, a, b)``."""
    dx = ax - bx
    dy = ay - by
    t = (dx * (px - bx) + dy * (py - by)) / (dx * dx + dy * dy)
    t = t if t < 1.0 else 1.0
    t = 0.0 if 0.0 > t else t
    return bx + dx * t, by + dy * t


@njit(cache=True)
def _circle_alpha(cx, cy, r1, ax, ay, bx, by):
    """Chipmunk's ``CircleSegmentQuery`` with a ray of radius 0: ``(hit, alpha)``."""
    dax = ax - cx
    day = ay - cy
    dbx = bx - cx
    dby = by - cy
    aa = dax * dax + day * day
    ab = dax * dbx + day * dby
    qa = aa - 2.0 * ab + (dbx * dbx + dby * dby)
    qb = ab - aa
    det = qb * qb - qa * (aa - r1 * r1)
    if det >= 0.0:
        t = (-qb - math.sqrt(det)) / qa
        if 0.0 <= t and t <= 1.0:
            return True, t
    return False, 1.0


@njit(cache=True)
def _segment_alpha(g, o, ax, ay, bx, by, length):
    """``cpShapeSegmentQuery`` of the segment shape at ``g[o:o+7]`` for the ray a->b (radius 0,
    ``length`` long), for a start outside the shape (see :func:`_inside`): its alpha, or NO_HIT.
    A segment whose two ends lie on one side of the ray's line, farther than its radius plus
    1 um, cannot be hit (neither its side nor its end caps): it is passed over first."""
    sax, say, sbx, sby, nx, ny, rad = g[o], g[o + 1], g[o + 2], g[o + 3], g[o + 4], g[o + 5], g[o + 6]
    ex = bx - ax
    ey = by - ay
    side_a = ex * (say - ay) - ey * (sax - ax)
    side_b = ex * (sby - ay) - ey * (sbx - ax)
    far = (rad + 1e-6) * length
    if (side_a > far and side_b > far) or (side_a < -far and side_b < -far):
        return NO_HIT
    d = (sax - ax) * nx + (say - ay) * ny
    r = rad + 0.0
    fnx, fny = (-nx, -ny) if d > 0.0 else (nx, ny)
    offx = fnx * r - ax
    offy = fny * r - ay
    s_ax = sax + offx
    s_ay = say + offy
    s_bx = sbx + offx
    s_by = sby + offy
    ddx = bx - ax
    ddy = by - ay
    if (ddx * s_ay - ddy * s_ax) * (ddx * s_by - ddy * s_bx) <= 0.0:
        d_offset = d + (-r if d > 0.0 else r)
        ad = -d_offset
        bd = (ddx * nx + ddy * ny) - d_offset
        if ad * bd < 0.0:
            return ad / (ad - bd)
        return NO_HIT
    if r != 0.0:
        hit1, t1 = _circle_alpha(sax, say, rad, ax, ay, bx, by)
        hit2, t2 = _circle_alpha(sbx, sby, rad, ax, ay, bx, by)
        hit, t = (hit1, t1) if t1 < t2 else (hit2, t2)
        if hit:
            return t
    return NO_HIT


@njit(cache=True)
def _poly_nearest(g, o, px, py):
    """Munk2D's ``PolyPointQuery`` (radius 0) of the polygon at row ``o``: ``(distance, x, y)``."""
    count = int(g[o])
    base = o + PLANE_W
    last = base + (count - 1) * PLANE_W
    v0x, v0y = g[last], g[last + 1]
    min_dist = math.inf
    min_sq = math.inf
    best_x, best_y = 0.0, 0.0
    outside = False
    for i in range(count):
        q = base + i * PLANE_W
        v1x, v1y = g[q], g[q + 1]
        outside = outside or (g[q + 2] * (px - v1x) + g[q + 3] * (py - v1y) > 0.0)
        cx, cy = _closest_on_segment(px, py, v0x, v0y, v1x, v1y)
        ex = px - cx
        ey = py - cy
        dsq = ex * ex + ey * ey
        if dsq < min_sq:
            min_sq = dsq
            dist = math.sqrt(dsq)
            if dist < min_dist:
                min_dist = dist
                best_x, best_y = cx, cy
        v0x, v0y = v1x, v1y
    dist = min_dist if outside else -min_dist
    return dist - 0.0, best_x, best_y


@njit(cache=True)
def _poly_alpha(g, o, ax, ay, bx, by):
    """``cpShapeSegmentQuery`` of the polygon at row ``o`` (radius 0) for the ray a->b, for a
    start outside it (see :func:`_inside`)."""
    count = int(g[o])
    base = o + PLANE_W
    alpha = NO_HIT
    for i in range(count):
        q = base + i * PLANE_W
        nx, ny = g[q + 2], g[q + 3]
        an = ax * nx + ay * ny
        d = an - (g[q] * nx + g[q + 1] * ny) - 0.0
        if d < 0.0:
            continue
        bn = bx * nx + by * ny
        if an - bn < 10e-6 and an - bn > -10e-6:
            continue
        t = d / (an - bn)
        if t < 0.0 or 1.0 < t:
            continue
        ptx = ax * (1.0 - t) + bx * t
        pty = ay * (1.0 - t) + by * t
        dt = nx * pty - ny * ptx
        qp = base + ((i - 1 + count) % count) * PLANE_W
        dt_min = nx * g[qp + 1] - ny * g[qp]
        dt_max = nx * g[q + 1] - ny * g[q]
        if dt_min <= dt and dt <= dt_max:
            alpha = t
    return alpha


@njit(cache=True)
def _item_alpha(g, item, ax, ay, bx, by, length):
    if item >= 0:
        return _segment_alpha(g, int(g[H_SEG]) + item * SEG_W, ax, ay, bx, by, length)
    o = int(g[int(g[H_POLYQ]) - item - 1])
    return _poly_alpha(g, o, ax, ay, bx, by)


@njit(cache=True)
def _inside(g, px, py):
    """Whether ``(px, py)`` is inside (or on) a shape: ``cpShapeSegmentQuery``'s point query
    (distance <= 0), which makes every ray from there read 0. Such a shape has the point in its
    bounding box, so it is in the point's cell."""
    cell, ncx, ncy = g[H_CELL], int(g[H_NX]), int(g[H_NY])
    ix = int(math.floor((px - g[H_OX]) / cell))
    iy = int(math.floor((py - g[H_OY]) / cell))
    if not (0 <= ix < ncx and 0 <= iy < ncy):
        return False
    c = int(g[H_CELLS]) + iy * ncx + ix
    items = int(g[H_ITEMS])
    for k in range(int(g[c]), int(g[c + 1])):
        item = int(g[items + k])
        if item >= 0:
            d, _, _ = _segment_nearest(g, int(g[H_SEG]) + item * SEG_W, px, py)
        else:
            d, _, _ = _poly_nearest(g, int(g[int(g[H_POLYQ]) - item - 1]), px, py)
        if d <= 0.0:
            return True
    return False


@njit(cache=True)
def _ray(g, ax, ay, bx, by, length):
    """The first hit's alpha on a->b (1.0 for none): a grid walk, cell by cell, stopped
    once the next cell begins beyond the best hit (every shape is in each cell within
    ``H_PAD`` of its bounding box, so rounding in the walk misses none)."""
    ox, oy, cell, ncx, ncy, pad = g[H_OX], g[H_OY], g[H_CELL], int(g[H_NX]), int(g[H_NY]), g[H_PAD]
    cells, items = int(g[H_CELLS]), int(g[H_ITEMS])
    gx = (ax - ox) / cell
    gy = (ay - oy) / cell
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    ddx = (bx - ax) / cell
    ddy = (by - ay) / cell
    step_x = 1 if ddx > 0.0 else -1
    step_y = 1 if ddy > 0.0 else -1
    t_dx = 1.0 / abs(ddx) if ddx != 0.0 else math.inf
    t_dy = 1.0 / abs(ddy) if ddy != 0.0 else math.inf
    t_x = ((ix + 1 - gx) if ddx > 0.0 else (gx - ix)) * t_dx if ddx != 0.0 else math.inf
    t_y = ((iy + 1 - gy) if ddy > 0.0 else (gy - iy)) * t_dy if ddy != 0.0 else math.inf
    best = 1.0
    slack = pad / length
    while 0 <= ix < ncx and 0 <= iy < ncy:
        c = cells + iy * ncx + ix
        for k in range(int(g[c]), int(g[c + 1])):
            a = _item_alpha(g, int(g[items + k]), ax, ay, bx, by, length)
            if a < best:
                best = a
        t_next = t_x if t_x < t_y else t_y
        if t_next > 1.0 or t_next > best + slack:
            break
        if t_x < t_y:
            ix += step_x
            t_x += t_dx
        else:
            iy += step_y
            t_y += t_dy
    return best


@njit(cache=True)
def cast_rays(idx, state, dirs, ray_range, geo, frac):
    """Every listed car's rays (``dirs``: the sensor's unit directions relative to the heading)
    as fractions of ``ray_range`` into ``frac`` rows; the ray ends are computed as
    ``RaySensor.cast_fractions`` computes them."""
    r = ray_range
    for i in idx:
        g = geo[i]
        x, y, h = state[i, 1], state[i, 2], state[i, 0]
        if _inside(g, x, y):
            frac[i, :] = 0.0
            continue
        c = math.cos(h)
        s = math.sin(h)
        for k in range(dirs.shape[0]):
            dx, dy = dirs[k, 0], dirs[k, 1]
            frac[i, k] = _ray(g, x, y, x + r * (dx * c - dy * s), y + r * (dx * s + dy * c), r)


# -- clearance -------------------------------------------------------------------------------
@njit(cache=True)
def _segment_nearest(g, o, px, py):
    """Chipmunk's ``cpSegmentShapePointQuery``: ``(distance, x, y)`` of the nearest surface point."""
    cx, cy = _closest_on_segment(px, py, g[o], g[o + 1], g[o + 2], g[o + 3])
    ex = px - cx
    ey = py - cy
    d = math.sqrt(ex * ex + ey * ey)
    r = g[o + 6]
    if d != 0.0:
        inv = 1.0 / d
        return d - r, cx + (ex * inv) * r, cy + (ey * inv) * r
    return d - r, cx, cy


@njit(cache=True)
def _nearest(g, px, py, lim):
    """``(found, distance, x, y, tie)``: the nearest wall or obstacle surface point within
    ``lim`` (strictly), searched ring by ring of grid cells; ``tie``: another shape at exactly
    that distance but another point (Chipmunk would take the one its tree visits first)."""
    ox, oy, cell, ncx, ncy, pad = g[H_OX], g[H_OY], g[H_CELL], int(g[H_NX]), int(g[H_NY]), g[H_PAD]
    cells, items = int(g[H_CELLS]), int(g[H_ITEMS])
    cx0 = int(math.floor((px - ox) / cell))
    cy0 = int(math.floor((py - oy) / cell))
    best, bx, by, bid, tie = lim, px, py, -(1 << 40), False
    ring = 0
    while (ring - 1) * cell <= best + pad:
        for iy in range(cy0 - ring, cy0 + ring + 1):
            if iy < 0 or iy >= ncy:
                continue
            edge = iy == cy0 - ring or iy == cy0 + ring
            ix = cx0 - ring
            while ix <= cx0 + ring:
                if 0 <= ix < ncx:
                    c = cells + iy * ncx + ix
                    for k in range(int(g[c]), int(g[c + 1])):
                        item = int(g[items + k])
                        if item >= 0:
                            o = int(g[H_SEG]) + item * SEG_W
                            reach = best + pad
                            if reach > 0.0:  # a capsule whose box is farther than the best cannot win or tie
                                r = g[o + 6]
                                gx = max(min(g[o], g[o + 2]) - r - px, px - max(g[o], g[o + 2]) - r, 0.0)
                                gy = max(min(g[o + 1], g[o + 3]) - r - py, py - max(g[o + 1], g[o + 3]) - r, 0.0)
                                if gx * gx + gy * gy > reach * reach:
                                    continue
                            d, qx, qy = _segment_nearest(g, o, px, py)
                        else:
                            d, qx, qy = _poly_nearest(g, int(g[int(g[H_POLYP]) - item - 1]), px, py)
                        if d < best:
                            best, bx, by, bid, tie = d, qx, qy, item, False
                        elif d == best and bid != -(1 << 40) and item != bid and (qx != bx or qy != by):
                            tie = True
                ix = ix + 1 if edge or ring == 0 else ix + 2 * ring
        ring += 1
        if ring > ncx + ncy:
            break
    return bid != -(1 << 40), best, bx, by, tie


@njit(cache=True)
def clearance(idx, state, geo, params, car_length, car_width, out, ties, hits, flags):
    """:func:`drivesim.env.outline_clearance` of every listed car into ``out`` (0 after a
    collision, as ``DriveEnv.step`` reports it; sub-envs in ``flags`` are skipped); ``ties[i]``
    flags a sub-env whose nearest point Chipmunk must decide (its ``out`` is then unset).
    Returns how many ties there are."""
    n_ties = 0
    for i in idx:
        ties[i] = False
        if flags[i] != 0:
            continue
        if hits[i] != 0:
            out[i] = 0.0
            continue
        x, y, ang = state[i, 1], state[i, 2], state[i, 0]
        lim = params[i, P_CLEAR_MAX]
        found, d, px, py, tie = _nearest(geo[i], x, y, lim)
        ties[i] = tie
        n_ties += tie
        if not found or d >= lim:
            out[i] = lim
            continue
        ux = px - x
        uy = py - y
        nrm = math.sqrt(ux * ux + uy * uy)
        hs = 0.0
        if nrm > 1e-9:
            c = math.cos(ang)
            s = math.sin(ang)
            ul = (ux * c + uy * s) / nrm
            ut = (-ux * s + uy * c) / nrm
            hs = (ul if ul > 0 else -ul) * car_length * 0.5 + (ut if ut > 0 else -ut) * car_width * 0.5
        out[i] = d - hs if d > hs else 0.0
    return n_ties


# -- progress, reward, episode end, observation ------------------------------------------------
# prog_i columns (int64) and prog_f columns (float64) of drivesim._batch.BatchCore
I_SEG, I_STEPS, I_LAPS, I_COLLISIONS = range(4)
F_S, F_DISTANCE, F_LAP_START, F_HEADING, F_TIME, F_SPEED, F_LAP_DONE = range(7)
# cfg entries (the shared settings)
(C_STEP_DT, C_MAX_STEPS, C_COLLISION_PENALTY, C_TIME_PENALTY, C_CONTACT_PENALTY, C_TERMINATE, C_MAX_SPEED,
 C_MAX_STEER) = range(8)
#: flags: the env's own code finishes this sub-env's step (non-finite state, off the track, lost projection)
NEEDS_ENV = 1


@njit(cache=True)
def _project(g, seg, x, y):
    """``Progress.project``'s walk from segment ``seg``: ``(segment, t, distance)``."""
    o, n = int(g[H_TRK]), int(g[H_NTRK])
    trk = g[o:o + n * TRK_W].reshape((n, TRK_W))  # the rows start with the traffic's T_CX..T_LEN columns
    i, t, dx, dy = walk(x, y, seg, trk)
    ex = dx - t * trk[i, T_TX]
    ey = dy - t * trk[i, T_TY]
    return i, t, math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def _clip1(v):
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


@njit(cache=True)
def step_tail(idx, state, geo, params, cfg, prog_i, prog_f, hits, touching, frac, ctrl, obs, rewards, term, trunc,
              flags):
    """``DriveEnv.step`` after the physics for every listed sub-env: progress and laps
    (``prog_f[i, F_LAP_DONE]`` gets the finished lap's unrounded time, else -1), reward,
    termination, truncation and the observation (rays from ``frac``); a sub-env that needs the
    env's own code is flagged in ``flags`` and left as it was. Returns ``(flagged, laps
    finished)`` counts."""
    pi = math.pi
    n_flagged = 0
    n_laps = 0
    for i in idx:
        g = geo[i]
        ang, x, y, vx, vy = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4]
        flags[i] = 0
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(ang)):
            flags[i] = NEEDS_ENV
            n_flagged += 1
            continue
        seg, t, dist = _project(g, prog_i[i, I_SEG], x, y)
        p = params[i]
        if dist > p[P_LOST] or dist > p[P_CORRIDOR] or x < p[P_XMIN] or y < p[P_YMIN] or x > p[P_XMAX] or y > p[P_YMAX]:
            flags[i] = NEEDS_ENV
            n_flagged += 1
            continue
        speed = vx * math.cos(ang) + vy * math.sin(ang)
        steps = prog_i[i, I_STEPS] + 1
        time = steps * cfg[C_STEP_DT]
        q = int(g[H_TRK]) + seg * TRK_W
        heading = g[q + 6]
        # Progress.advance
        s_new = g[q + 5] + t
        length = p[P_LENGTH]
        delta = s_new - prog_f[i, F_S]
        if delta > length / 2:
            delta -= length
        elif delta < -length / 2:
            delta += length
        distance = prog_f[i, F_DISTANCE] + delta
        prog_f[i, F_LAP_DONE] = -1.0
        if distance >= (prog_i[i, I_LAPS] + 1) * length:
            prog_i[i, I_LAPS] += 1
            n_laps += 1
            prog_f[i, F_LAP_DONE] = time - prog_f[i, F_LAP_START]
            prog_f[i, F_LAP_START] = time
        prog_i[i, I_SEG] = seg
        prog_i[i, I_STEPS] = steps
        prog_f[i, F_S] = s_new
        prog_f[i, F_DISTANCE] = distance
        prog_f[i, F_HEADING] = heading
        prog_f[i, F_TIME] = time
        prog_f[i, F_SPEED] = speed
        h = hits[i]
        prog_i[i, I_COLLISIONS] += h
        reward = p[P_REWARD_PER_M] * delta - cfg[C_COLLISION_PENALTY] * h - cfg[C_TIME_PENALTY]
        if touching[i] != 0 and cfg[C_CONTACT_PENALTY] != 0.0:
            reward -= cfg[C_CONTACT_PENALTY]
        rewards[i] = reward
        term[i] = h > 0 and cfg[C_TERMINATE] != 0.0
        trunc[i] = (not term[i]) and steps >= cfg[C_MAX_STEPS]
        # car_observation
        n = frac.shape[1]
        for k in range(n):
            obs[i, k] = frac[i, k]
        rel = (ang - heading + pi) % (2 * pi) - pi
        obs[i, n] = _clip1(speed / cfg[C_MAX_SPEED])
        obs[i, n + 1] = _clip1(ctrl[i, 0] / cfg[C_MAX_STEER])
        obs[i, n + 2] = _clip1(rel / pi)
    return n_flagged, n_laps
