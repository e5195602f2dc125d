"""Compiled kernels of the traffic layer (:mod:`drivesim.fleet`), one call for every car.

Why compiled: the budget for 8 traffic cars is a few microseconds a physics sub-step
(``bench/bench_traffic.py``). A numpy expression over 8 cars costs about 0.4 us per
operation and the tyre model has about 80 of them (30+ us a sub-step), and a Python loop
costs about 4 us a car; one numba call over all cars costs about 1 us. The kernels are
plain loops over plain float arrays, readable as Python; numba compiles them on first use
(``cache=True`` keeps the machine code between processes).

Conventions: SI units; ``rows[i]`` is car ``i``'s row in the pymunk batch buffers (bodies in
Chipmunk's iteration order); ``state`` rows are ``[angle, x, y, vx, vy, w]``. The per-car and
per-track data travel packed in a few 2-D arrays (columns below), because every array a
compiled call takes costs about 0.2 us to pass.

Why this module is long: it holds every kernel of the traffic layer (tyre model, centreline
projection, IDM and the offset changes, pure pursuit, rays against boxes, the nearest box),
which share the column constants above and call one another (numba compiles and inlines them
together); the tyre kernel is a line-for-line port of ``Car.substep``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# columns of the per-car tyre constants (CarParams and friction folded in; see Car._constants)
(K_STEER_LIM, K_MAX_STEER, K_MAX_DRIVE, K_MAX_POWER, K_MAX_BRAKE, K_MAX_REV_F, K_MAX_REV_V, K_MU_MG, K_DRAG,
 K_ROLL_F, K_INV_M, K_INV_I, K_A, K_B, K_BF0, K_BR0, K_VMAX2, K_VMAX, K_F_CAP, K_TRANSFER) = range(20)
N_CONSTS = 20

# columns of the behaviour parameters (drivesim.traffic.BEHAVIOUR_FIELDS, in this order)
(B_V0, B_T, B_S0, B_AMAX, B_B, B_POLITE, B_THRESHOLD, B_SAFE, B_LAT_SPEED, B_CORNER, B_OVERTAKE) = range(11)
N_BEHAVIOUR = 11

# state columns (pymunk's batch layout)
S_ANGLE, S_X, S_Y, S_VX, S_VY, S_W = range(6)
# ctrl columns: road-wheel angle (rad), commands in [-1, 1], residual sideways slip of each axle (m/s)
C_STEER, C_STEER_CMD, C_THROTTLE, C_SLIP_F, C_SLIP_R = range(5)
N_CTRL = 5
# kin columns: pose, velocity, centreline arc length and lateral offset, signed forward speed
# (the last three in the order of the part columns, so that they are copied as one block)
Q_X, Q_Y, Q_ANGLE, Q_VX, Q_VY, Q_S, Q_D, Q_SPEED = range(8)
N_KIN = 8
# lanes columns: the lane (offset) aimed at, the car's own offset, the offset commanded now,
# seconds before another change, gap to the car ahead (m), 1 if controlled from outside
L_LANE, L_HOME, L_CMD, L_COOLDOWN, L_GAP, L_CONTROLLED = range(6)
N_LANES = 6
# trk columns (per centreline vertex/segment): point, unit tangent, segment length, arc length at
# its start, curve speed at full grip
T_CX, T_CY, T_TX, T_TY, T_LEN, T_S0, T_VMAX = range(7)
N_TRK = 7
# part columns (participants of the behaviour model): arc length, lateral offset, speed, length
P_S, P_D, P_V, P_LEN = range(4)
# geo entries
(G_DT, G_BAND, G_LANE_STEP, G_MAX_OFF, G_WHEELBASE, G_CG_REAR, G_MAX_STEER, G_MASS, G_DRAG, G_ROLL_F, G_MAX_DRIVE,
 G_MAX_POWER, G_MAX_BRAKE, G_WIDTH, G_LENGTH_TRACK) = range(15)
N_GEO = 15


@njit(cache=True)
def tyre_substep(state, out, rows, consts, ctrl, dt):
    """One physics sub-step of the tyre model for every car: the same arithmetic as
    :meth:`drivesim.car.Car.substep`. Reads ``state`` (all bodies), writes the new
    ``[vx, vy, w]`` of every body into ``out`` (bodies that are not cars keep theirs)."""
    for r in range(state.shape[0]):
        out[r, 0] = state[r, S_VX]
        out[r, 1] = state[r, S_VY]
        out[r, 2] = state[r, S_W]
    for i in range(rows.shape[0]):
        tyre_car(state[rows[i]], out[rows[i]], consts[i], ctrl[i], dt)


@njit(cache=True)
def tyre_car(st8, out, k, cr, dt):
    """The tyre model of one car for one sub-step (:meth:`drivesim.car.Car.substep`'s
    arithmetic): ``st8`` its body's ``[angle, x, y, vx, vy, w]``, ``out`` gets its new
    ``[vx, vy, w]``; ``k`` its tyre constants, ``cr`` its ctrl row (steering updated, slips
    written). Shared by the traffic (:func:`tyre_substep`) and the batched env."""
    # steering with a rate limit
    st = cr[C_STEER]
    target = cr[C_STEER_CMD] * k[K_MAX_STEER]
    lim = k[K_STEER_LIM]
    if target > st + lim:
        st += lim
    elif target < st - lim:
        st -= lim
    else:
        st = target
    cr[C_STEER] = st
    ang = st8[S_ANGLE]
    vx = st8[S_VX]
    vy = st8[S_VY]
    w = st8[S_W]
    c = math.cos(ang)
    s = math.sin(ang)
    v_long = vx * c + vy * s
    # longitudinal force
    th = cr[C_THROTTLE]
    f = 0.0
    braking = th == 0.0
    if th > 0.0:
        if v_long < -0.5:
            f = th * k[K_MAX_BRAKE]
            braking = True
        else:
            md = k[K_MAX_DRIVE]
            f = th * (md if v_long < 1.0 or k[K_MAX_POWER] / v_long > md else k[K_MAX_POWER] / v_long)
    elif th < 0.0:
        if v_long > 0.5:
            f = th * k[K_MAX_BRAKE]
            braking = True
        elif v_long > -k[K_MAX_REV_V]:
            f = th * k[K_MAX_REV_F]
    f_cap = k[K_F_CAP]
    if f > f_cap:
        f = f_cap
    elif f < -f_cap:
        f = -f_cap
    f_used = f
    f -= k[K_DRAG] * v_long * (v_long if v_long > 0.0 else -v_long)
    if v_long > 0.0:
        f -= k[K_ROLL_F]
    elif v_long < 0.0:
        f += k[K_ROLL_F]
    inv_m = k[K_INV_M]
    inv_i = k[K_INV_I]
    dv = f * inv_m * dt
    if v_long != 0.0 and (v_long + dv) * v_long < 0.0 and (braking or f_used == 0.0):
        dv = -v_long
    vx += dv * c
    vy += dv * s
    # lateral tyre impulses, clipped to each axle's share of the friction circle
    grip = f_used / k[K_MU_MG]
    grip = 1.0 - grip * grip
    grip = math.sqrt(grip) if grip > 0.0 else 0.0
    sf = math.sin(ang + st)
    cf = math.cos(ang + st)
    nfx = -sf
    nfy = cf
    nrx = -s
    nry = c
    a = k[K_A]
    b = k[K_B]
    rfx = a * c
    rfy = a * s
    rrx = -b * c
    rry = -b * s
    uf = (vx - w * rfy) * nfx + (vy + w * rfx) * nfy
    ur = (vx - w * rry) * nrx + (vy + w * rrx) * nry
    crf = rfx * nfy - rfy * nfx
    crr = rrx * nry - rry * nrx
    kff = inv_m + crf * crf * inv_i
    krr = inv_m + crr * crr * inv_i
    kfr = (nfx * nrx + nfy * nry) * inv_m + crf * crr * inv_i
    det = kff * krr - kfr * kfr
    jf = (-uf * krr + ur * kfr) / det
    jr = (-ur * kff + uf * kfr) / det
    shift = k[K_TRANSFER] * f_used
    bf = (k[K_BF0] - shift) * grip
    br = (k[K_BR0] + shift) * grip
    if jf > bf or jf < -bf or jr > br or jr < -br:
        jf = bf if jf > bf else (-bf if jf < -bf else jf)
        jr = (-ur - kfr * jf) / krr
        jr = br if jr > br else (-br if jr < -br else jr)
        jf = (-uf - kfr * jr) / kff
        jf = bf if jf > bf else (-bf if jf < -bf else jf)
    cr[C_SLIP_F] = uf + kff * jf + kfr * jr
    cr[C_SLIP_R] = ur + kfr * jf + krr * jr
    vx += (jf * nfx + jr * nrx) * inv_m
    vy += (jf * nfy + jr * nry) * inv_m
    w += (crf * jf + crr * jr) * inv_i
    sp2 = vx * vx + vy * vy
    if sp2 > k[K_VMAX2]:
        q = k[K_VMAX] / math.sqrt(sp2)
        vx *= q
        vy *= q
    out[0] = vx
    out[1] = vy
    out[2] = w


@njit(cache=True)
def walk(x, y, seg, trk):
    """``Progress.project``'s walk along the centreline rows ``trk`` (columns ``T_CX`` to
    ``T_LEN``) from segment ``seg`` to the one that holds the foot of ``(x, y)``:
    ``(segment, t along it, dx, dy from its start)``. The traffic's :func:`project` and the
    batched env's projection both walk with it."""
    cx, cy, tx, ty, seg_len = trk[:, T_CX], trk[:, T_CY], trk[:, T_TX], trk[:, T_TY], trk[:, T_LEN]
    n = cx.shape[0]
    i = seg
    dx = x - cx[i]
    dy = y - cy[i]
    t = dx * tx[i] + dy * ty[i]
    for _ in range(64):
        if t > seg_len[i]:
            j = i + 1 if i + 1 < n else 0
            dxj = x - cx[j]
            dyj = y - cy[j]
            tj = dxj * tx[j] + dyj * ty[j]
            if tj < 0.0:
                i, t, dx, dy = j, 0.0, dxj, dyj
                break
            i, t, dx, dy = j, tj, dxj, dyj
        elif t < 0.0:
            j = i - 1 if i > 0 else n - 1
            dxj = x - cx[j]
            dyj = y - cy[j]
            tj = dxj * tx[j] + dyj * ty[j]
            if tj > seg_len[j]:
                t = 0.0
                break
            i, t, dx, dy = j, tj, dxj, dyj
        else:
            break
    return i, t, dx, dy


@njit(cache=True)
def project(x, y, seg, trk, lost):
    """Centreline projection of one point, walking from segment ``seg`` (a full search when
    the walk ends farther than ``lost``): ``(segment, s, signed lateral offset)``."""
    cx, cy, tx, ty, seg_len, s0 = trk[:, T_CX], trk[:, T_CY], trk[:, T_TX], trk[:, T_TY], trk[:, T_LEN], trk[:, T_S0]
    n = cx.shape[0]
    i, t, dx, dy = walk(x, y, seg, trk)
    lat = dx * -ty[i] + dy * tx[i]
    ex = dx - t * tx[i]
    ey = dy - t * ty[i]
    if ex * ex + ey * ey > lost * lost:  # lost (teleported, or a long way round): full search
        best = 1e300
        for j in range(n):
            dxj = x - cx[j]
            dyj = y - cy[j]
            tj = dxj * tx[j] + dyj * ty[j]
            tj = 0.0 if tj < 0.0 else (seg_len[j] if tj > seg_len[j] else tj)
            ex = dxj - tj * tx[j]
            ey = dyj - tj * ty[j]
            d2 = ex * ex + ey * ey
            if d2 < best:
                best, i, t, lat = d2, j, tj, dxj * -ty[j] + dyj * tx[j]
    return i, s0[i] + t, lat


@njit(cache=True)
def sync_cars(state, rows, kin, seg, trk, lost):
    """Copy every car's pose and velocity out of ``state`` into ``kin``, with its signed
    forward speed and its centreline projection (``seg``, arc length, lateral offset)."""
    for i in range(rows.shape[0]):
        r = rows[i]
        a = state[r, S_ANGLE]
        x = state[r, S_X]
        y = state[r, S_Y]
        vx = state[r, S_VX]
        vy = state[r, S_VY]
        kin[i, Q_X] = x
        kin[i, Q_Y] = y
        kin[i, Q_ANGLE] = a
        kin[i, Q_VX] = vx
        kin[i, Q_VY] = vy
        kin[i, Q_SPEED] = vx * math.cos(a) + vy * math.sin(a)
        seg[i], kin[i, Q_S], kin[i, Q_D] = project(x, y, seg[i], trk, lost)


@njit(cache=True)
def idm(v, v0, gap, dv, T, s0, a_max, b):
    """The Intelligent Driver Model's acceleration (Treiber): ``a_max * (1 - (v/v0)^4 -
    (s*/gap)^2)`` with ``s* = s0 + max(0, v*T + v*dv / (2 sqrt(a_max b)))``; ``gap`` is the
    bumper-to-bumper distance to the leader (``inf``: free road), ``dv`` the closing speed.
    A desired speed ``v0 <= 0`` (a stopped car) brakes at ``b``."""
    if v0 <= 0.0:
        return -b
    vr = v / v0 if v > 0.0 else 0.0
    free = 1.0 - vr * vr * vr * vr
    if gap >= 1e9:
        return a_max * free
    star = v * T + v * dv / (2.0 * math.sqrt(a_max * b))
    star = s0 + (star if star > 0.0 else 0.0)
    g = gap if gap > 0.05 else 0.05
    return a_max * (free - (star / g) * (star / g))


@njit(cache=True)
def _neighbours(i, lane, band, ps, pd, L, n_all):
    """Nearest participant ahead and behind car ``i`` within ``band`` of offset ``lane``:
    ``(ahead index or -1, distance ahead, behind index or -1, distance behind)``, centre to
    centre along the centreline."""
    ahead, behind = -1, -1
    da, db = 1e18, 1e18
    si = ps[i]
    for j in range(n_all):
        if j == i:
            continue
        dd = pd[j] - lane
        if dd > band or dd < -band:
            continue
        ds = ps[j] - si
        ds = ds - L * math.floor(ds / L)  # [0, L)
        if ds < L * 0.5:
            if ds < da:
                da, ahead = ds, j
        else:
            ds = L - ds
            if ds < db:
                db, behind = ds, j
    return ahead, da, behind, db


@njit(cache=True)
def _accel_behind(j, gap, dv, pv, beh, n_cars):
    """IDM acceleration of participant ``j`` following at ``gap`` (agents outside the fleet,
    e.g. the ego car, are judged with the default comfortable braking)."""
    if j < n_cars:
        return idm(pv[j], beh[j, B_V0], gap, dv, beh[j, B_T], beh[j, B_S0], beh[j, B_AMAX], beh[j, B_B])
    return idm(pv[j], 30.0, gap, dv, 1.0, 2.0, 2.0, 3.0)


@njit(cache=True)
def decide(part, n_cars, beh, lanes, seg, kin, trk, geo, ctrl):
    """The behaviour model, once per policy step, for every car not ``controlled``.

    Participants ``0..n_cars-1`` are the fleet's cars, the rest other cars that the traffic
    reacts to (the ego car): arc length ``ps``, lateral offset ``pd``, speed ``pv``, length
    ``plen``. Per car: IDM on the nearest participant ahead within a lateral band of its
    lane; a MOBIL-like offset change (own gain minus politeness times the new follower's
    loss above a threshold, the new follower braking no harder than the safe limit) where
    the road is wide enough; pure pursuit on the offset ``cmd`` (which moves towards
    ``lane`` at the lateral speed); the curve speed limit ``vprof`` (scaled by the square
    root of the corner grip share). Writes ``steer_cmd``, ``throttle`` and ``gap_out``.

    ``geo``: the ``G_*`` entries (rates, lane geometry, the car's parameters, the track length).
    """
    ps, pd, pv, plen = part[:, P_S], part[:, P_D], part[:, P_V], part[:, P_LEN]
    lane, home, cmd, cooldown = lanes[:, L_LANE], lanes[:, L_HOME], lanes[:, L_CMD], lanes[:, L_COOLDOWN]
    gap_out, controlled = lanes[:, L_GAP], lanes[:, L_CONTROLLED]
    cx, cy, tx, ty, seg_len, s0 = trk[:, T_CX], trk[:, T_CY], trk[:, T_TX], trk[:, T_TY], trk[:, T_LEN], trk[:, T_S0]
    vprof = trk[:, T_VMAX]
    steer_cmd, throttle = ctrl[:, C_STEER_CMD], ctrl[:, C_THROTTLE]
    dt, band, lane_step, max_off = geo[G_DT], geo[G_BAND], geo[G_LANE_STEP], geo[G_MAX_OFF]
    wheelbase, cg_rear, max_steer = geo[G_WHEELBASE], geo[G_CG_REAR], geo[G_MAX_STEER]
    mass, drag, roll_f = geo[G_MASS], geo[G_DRAG], geo[G_ROLL_F]
    max_drive, max_power, max_brake = geo[G_MAX_DRIVE], geo[G_MAX_POWER], geo[G_MAX_BRAKE]
    L = geo[G_LENGTH_TRACK]
    n_all = ps.shape[0]
    n_seg = cx.shape[0]
    for i in range(n_cars):
        if controlled[i] > 0.5:
            continue
        b = beh[i]
        v = pv[i]
        # -- longitudinal: IDM on the leader in the current lane and the target lane
        a_cur = 1e9
        a_lane = 0.0  # in the lane alone: what an offset change is weighed against
        gap_min = 1e18
        for which in range(2):
            ln = pd[i] if which == 0 else lane[i]
            ahead, da, _, _ = _neighbours(i, ln, band, ps, pd, L, n_all)
            if ahead >= 0:
                gap = da - 0.5 * (plen[i] + plen[ahead])
                gap_min = gap if gap < gap_min else gap_min
                acc = idm(v, b[B_V0], gap, v - pv[ahead], b[B_T], b[B_S0], b[B_AMAX], b[B_B])
            else:
                acc = idm(v, b[B_V0], 1e18, 0.0, b[B_T], b[B_S0], b[B_AMAX], b[B_B])
            a_cur = acc if acc < a_cur else a_cur
            a_lane = acc
        gap_out[i] = gap_min
        # -- lateral: a MOBIL-like change of offset
        if cooldown[i] > 0.0:
            cooldown[i] -= dt
        elif b[B_OVERTAKE] > 0.5 and b[B_V0] > 0.0 and lane[i] == cmd[i] and -0.3 < pd[i] - lane[i] < 0.3:
            best_gain = b[B_THRESHOLD]
            best_lane = lane[i]
            for side in range(3):
                if side == 2:  # back to the car's own offset when that pays
                    if lane[i] == home[i]:
                        continue
                    cand = home[i]
                else:
                    cand = lane[i] + (lane_step if side == 0 else -lane_step)
                if cand > max_off or cand < -max_off:
                    continue
                ahead, da, behind, db = _neighbours(i, cand, band, ps, pd, L, n_all)
                if ahead >= 0:
                    gap = da - 0.5 * (plen[i] + plen[ahead])
                    if gap < b[B_S0]:
                        continue
                    a_new = idm(v, b[B_V0], gap, v - pv[ahead], b[B_T], b[B_S0], b[B_AMAX], b[B_B])
                else:
                    a_new = idm(v, b[B_V0], 1e18, 0.0, b[B_T], b[B_S0], b[B_AMAX], b[B_B])
                loss = 0.0
                if behind >= 0:
                    gb = db - 0.5 * (plen[i] + plen[behind])
                    if gb < 1.0:
                        continue
                    a_after = _accel_behind(behind, gb, pv[behind] - v, pv, beh, n_cars)
                    if a_after < -b[B_SAFE]:
                        continue
                    loss = -a_after if a_after < 0.0 else 0.0
                gain = a_new - a_lane - b[B_POLITE] * loss
                if side == 2:
                    gain += b[B_THRESHOLD] + 0.01  # back home as soon as it costs nothing
                if gain > best_gain:
                    best_gain = gain
                    best_lane = cand
            if best_lane != lane[i]:
                lane[i] = best_lane
                cooldown[i] = 2.0
        # the commanded offset moves towards the lane at the lateral speed
        step = b[B_LAT_SPEED] * dt
        dl = lane[i] - cmd[i]
        cmd[i] = lane[i] if -step <= dl <= step else cmd[i] + (step if dl > 0 else -step)
        # -- curve speed: the slowest planned speed over the next ~0.6 s
        k = seg[i]
        horizon = 0.6 * v if v > 4.0 / 0.6 else 4.0
        vc = vprof[k]
        acc_s = 0.0
        while acc_s < horizon:
            acc_s += seg_len[k]
            k = k + 1 if k + 1 < n_seg else 0
            vc = vprof[k] if vprof[k] < vc else vc
        vc *= math.sqrt(b[B_CORNER])
        a_curve = 2.0 * (vc - v)
        acc = a_cur if a_cur < a_curve else a_curve
        # -- throttle: the force that gives ``acc``, drag and rolling resistance included
        f = mass * acc + drag * v * (v if v > 0.0 else -v) + (roll_f if v > 0.0 else 0.0)
        if f >= 0.0:
            avail = max_drive if v < 1.0 or max_power / v > max_drive else max_power / v
            th = f / avail
            th = 1.0 if th > 1.0 else th
        elif v > 0.5:
            th = f / max_brake
            th = -1.0 if th < -1.0 else th
        else:
            th = 0.0  # at a standstill: hold (a negative throttle would reverse)
        throttle[i] = th
        # -- steering: pure pursuit from the rear axle to a point ahead on the offset path
        ang = kin[i, Q_ANGLE]
        c = math.cos(ang)
        s = math.sin(ang)
        rx = kin[i, Q_X] - cg_rear * c
        ry = kin[i, Q_Y] - cg_rear * s
        look = 3.0 + 0.45 * (v if v > 0.0 else -v)
        look = 5.0 if look < 5.0 else (22.0 if look > 22.0 else look)
        # walk forward from the car's foot point (arc length ps[i] on segment seg[i]) to s + look
        kk = seg[i]
        rem = look
        left = seg_len[kk] - (ps[i] - s0[kk])
        while rem > left:
            rem -= left
            kk = kk + 1 if kk + 1 < n_seg else 0
            left = seg_len[kk]
        along = seg_len[kk] - left + rem
        px = cx[kk] + tx[kk] * along - ty[kk] * cmd[i]
        py = cy[kk] + ty[kk] * along + tx[kk] * cmd[i]
        qx = px - rx
        qy = py - ry
        alpha = math.atan2(-qx * s + qy * c, qx * c + qy * s)
        dist = math.sqrt(qx * qx + qy * qy)
        delta = math.atan2(2.0 * wheelbase * math.sin(alpha), dist if dist > 1e-3 else 1e-3)
        sc = delta / max_steer
        steer_cmd[i] = -1.0 if sc < -1.0 else (1.0 if sc > 1.0 else sc)


@njit(cache=True)
def rays_vs_boxes(ox, oy, heading, dirs, ray_range, kin, dims, frac, hit):
    """Rays from ``(ox, oy)`` (unit directions ``dirs`` (k, 2) relative to ``heading``)
    against oriented boxes (centre and angle from ``kin``, half length and half width from
    ``dims`` (n, 2)), by the slab method in each box's frame. ``frac`` holds each ray's
    distance so far as a fraction of ``ray_range`` (the static walls' reading) and is
    lowered where a box is nearer; ``hit`` gets that box's index (untouched elsewhere)."""
    bx, by, bang = kin[:, Q_X], kin[:, Q_Y], kin[:, Q_ANGLE]
    hl, hw = dims[:, 0], dims[:, 1]
    dir_x, dir_y = dirs[:, 0], dirs[:, 1]
    ch = math.cos(heading)
    sh = math.sin(heading)
    n_rays = dir_x.shape[0]
    for j in range(bx.shape[0]):
        dxc = bx[j] - ox
        dyc = by[j] - oy
        reach = ray_range + math.sqrt(hl[j] * hl[j] + hw[j] * hw[j])
        if dxc * dxc + dyc * dyc > reach * reach:
            continue
        c = math.cos(bang[j])
        s = math.sin(bang[j])
        lx = -(dxc * c + dyc * s)  # ray origin in the box's frame
        ly = -(-dxc * s + dyc * c)
        for k in range(n_rays):
            wx = dir_x[k] * ch - dir_y[k] * sh  # world direction
            wy = dir_x[k] * sh + dir_y[k] * ch
            ux = wx * c + wy * s  # box-frame direction
            uy = -wx * s + wy * c
            t0 = 0.0
            t1 = frac[k] * ray_range
            miss = False
            for axis in range(2):
                o = lx if axis == 0 else ly
                u = ux if axis == 0 else uy
                h = hl[j] if axis == 0 else hw[j]
                if -1e-12 < u < 1e-12:
                    if o < -h or o > h:
                        miss = True
                        break
                else:
                    ta = (-h - o) / u
                    tb = (h - o) / u
                    if ta > tb:
                        ta, tb = tb, ta
                    t0 = ta if ta > t0 else t0
                    t1 = tb if tb < t1 else t1
                    if t0 > t1:
                        miss = True
                        break
            if not miss and t0 < frac[k] * ray_range:
                frac[k] = t0 / ray_range
                hit[k] = j


@njit(cache=True)
def nearest_box(ox, oy, ang, hl0, hw0, ovx, ovy, kin, dims):
    """The box nearest to the box at ``(ox, oy, ang)``: ``(index or -1, gap, closing
    speed)``. The gap is the widest separation of the two boxes' projections on their four
    axes (exact when they are side by side or nose to tail, a slight under-estimate when
    only their corners face each other; 0 when they touch); the closing speed is along the
    line between the centres, positive when approaching."""
    bx, by, bang, bvx, bvy = kin[:, Q_X], kin[:, Q_Y], kin[:, Q_ANGLE], kin[:, Q_VX], kin[:, Q_VY]
    hl, hw = dims[:, 0], dims[:, 1]
    best = -1
    gap = 1e18
    closing = 0.0
    c0 = math.cos(ang)
    s0 = math.sin(ang)
    for j in range(bx.shape[0]):
        dx = bx[j] - ox
        dy = by[j] - oy
        c = math.cos(bang[j])
        s = math.sin(bang[j])
        g = -1e18
        for axis in range(4):
            if axis == 0:
                ax, ay = c0, s0
            elif axis == 1:
                ax, ay = -s0, c0
            elif axis == 2:
                ax, ay = c, s
            else:
                ax, ay = -s, c
            e0 = abs(ax * c0 + ay * s0) * hl0 + abs(-ax * s0 + ay * c0) * hw0
            e1 = abs(ax * c + ay * s) * hl[j] + abs(-ax * s + ay * c) * hw[j]
            sep = abs(dx * ax + dy * ay) - e0 - e1
            g = sep if sep > g else g
        g = g if g > 0.0 else 0.0
        if g < gap:
            best = j
            gap = g
            dist = math.sqrt(dx * dx + dy * dy)
            closing = ((ovx - bvx[j]) * dx + (ovy - bvy[j]) * dy) / dist if dist > 1e-9 else 0.0
    return best, gap, closing
