"""The car: a dynamic pymunk body with a simple tyre model (SI units throughout).

Per physics sub-step (:meth:`Car.substep`):

- steering moves towards the commanded angle at most ``steer_rate`` rad/s, up to ``max_steer``;
- throttle in (0, 1] drives (force limited by ``max_drive_force``, ``max_power`` and, like
  traction control and ABS, ``traction_limit`` of the grip budget); a
  negative throttle brakes while the car rolls forward and then reverses (up to
  ``max_reverse_speed``); braking never reverses the direction of travel by itself;
- aerodynamic drag ``drag * v|v|`` and rolling resistance ``rolling * m * g``;
- lateral tyre friction: an impulse at each axle cancels the wheel's sideways velocity
  (a 2x2 solve, so the car follows the bicycle-model line) as long as it stays inside the
  axle's grip budget ``mu * friction * N_axle * dt`` (a friction circle shared with the
  longitudinal force; braking shifts load ``F * cg_height / wheelbase`` to the front axle,
  drive to the rear); beyond it the impulse is clipped and the car skids: the front slides
  (understeer) when cornering too fast, the rear (oversteer) when braking hard in a bend.

Positive steering turns left (counter-clockwise: the world's y axis points up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

# the private cffi binding (probed once in drivesim.chipmunk): about 3x cheaper than the property
# wrappers in the hot loop
from .chipmunk import AVAILABLE as _RAW, lib as _lib

G = 9.81

#: collision categories (pymunk ShapeFilter bits)
CAT_WALL = 0b0001
CAT_OBSTACLE = 0b0010
CAT_CAR = 0b0100
#: collision types
COLL_CAR = 1
COLL_STATIC = 2
COLL_TRAFFIC = 3  # the cars of a drivesim.fleet.Fleet


@dataclass(frozen=True)
class CarParams:
    """Physical parameters of the car (a mid-size saloon)."""

    length: float = 4.5  # m, body length
    width: float = 1.8  # m, body width
    mass: float = 1400.0  # kg
    wheelbase: float = 2.7  # m
    cg_to_front: float = 1.3  # m, centre of mass to front axle (rear: wheelbase - this)
    cg_height: float = 0.55  # m: braking moves load to the front axle, driving to the rear
    max_steer: float = math.radians(30.0)  # rad, road-wheel angle at full lock
    steer_rate: float = math.radians(90.0)  # rad/s, steering rate limit
    max_drive_force: float = 7000.0  # N at the wheels, low speed
    max_power: float = 90_000.0  # W
    max_brake_force: float = 13_000.0  # N
    max_reverse_force: float = 4000.0  # N
    max_reverse_speed: float = 8.0  # m/s
    mu: float = 1.0  # tyre-road friction coefficient on dry asphalt (times `friction`)
    traction_limit: float = 0.8  # share of the grip budget drive and brakes may use (traction control, ABS)
    drag: float = 0.42  # N/(m/s)^2: 0.5 * rho * Cd * A
    rolling: float = 0.015  # rolling-resistance coefficient
    max_speed: float = 50.0  # m/s, hard cap (guards the physics against tunnelling)
    wall_friction: float = 0.5
    elasticity: float = 0.2

    @property
    def cg_to_rear(self) -> float:
        return self.wheelbase - self.cg_to_front


def car_moment(p: CarParams) -> float:
    """The car body's moment of inertia (a box, plus 10% for the load's spread)."""
    return pymunk.moment_for_box(p.mass, (p.length, p.width)) * 1.1


def tyre_constants(p: CarParams, friction: float, dt: float) -> tuple:
    """The per-sub-step constants of the tyre model for ``dt`` seconds (shared by
    :meth:`Car.substep` and the traffic kernel, :mod:`drivesim._fleet_kernels`)."""
    mu_eff = p.mu * float(friction)
    m = p.mass
    n_front = m * G * p.cg_to_rear / p.wheelbase
    n_rear = m * G * p.cg_to_front / p.wheelbase
    return (p.steer_rate * dt, p.max_steer, p.max_drive_force, p.max_power, p.max_brake_force,
            p.max_reverse_force, p.max_reverse_speed, mu_eff * p.mass * G, p.drag, p.rolling * p.mass * G,
            1.0 / m, 1.0 / car_moment(p), p.cg_to_front, p.cg_to_rear, mu_eff * n_front * dt,
            mu_eff * n_rear * dt, p.max_speed * p.max_speed, p.max_speed,
            p.traction_limit * mu_eff * p.mass * G, mu_eff * dt * p.cg_height / p.wheelbase)


class Car:
    """A pymunk car in ``space``; call :meth:`set_controls` then :meth:`substep` (which also
    steps the space) once per physics sub-step."""

    def __init__(self, space: pymunk.Space, params: CarParams | None = None, friction: float = 1.0, group: int = 1):
        self.p = p = params or CarParams()
        self.space = space
        self.friction = float(friction)
        self.group = group
        self.moment = car_moment(p)
        self.body: pymunk.Body | None = None
        self.shape: pymunk.Poly | None = None
        self.steer = 0.0  # rad, current road-wheel angle
        self.steer_cmd = 0.0  # in [-1, 1]
        self.throttle = 0.0  # in [-1, 1]
        self._recompute()
        self.reset(0.0, 0.0, 0.0)

    def _recompute(self) -> None:
        p = self.p
        self.mu_eff = p.mu * self.friction
        m = p.mass
        self.n_front = m * G * p.cg_to_rear / p.wheelbase
        self.n_rear = m * G * p.cg_to_front / p.wheelbase
        self.inv_m = 1.0 / m
        self.inv_i = 1.0 / self.moment
        self._k = None

    def set_friction(self, friction: float) -> None:
        self.friction = float(friction)
        self._recompute()

    def reset(self, x: float, y: float, heading: float, speed: float = 0.0) -> None:
        """Place a fresh body at ``(x, y)`` facing ``heading`` (a new body, so no contact
        state carries over between episodes)."""
        p = self.p
        if self.body is not None:
            self.space.remove(self.body, self.shape)
        body = pymunk.Body(p.mass, self.moment)
        body.position = (x, y)
        body.angle = heading
        body.velocity = (speed * math.cos(heading), speed * math.sin(heading))
        shape = pymunk.Poly.create_box(body, (p.length, p.width), radius=0.0)
        shape.friction = p.wall_friction
        shape.elasticity = p.elasticity
        shape.collision_type = COLL_CAR
        shape.filter = pymunk.ShapeFilter(group=self.group, categories=CAT_CAR)
        self.space.add(body, shape)
        self.body, self.shape = body, shape
        self._cbody = body._body
        self._cspace = self.space._space
        self._fresh = True
        self.steer = 0.0
        self.steer_cmd = 0.0
        self.throttle = 0.0
        self.front_slip = 0.0
        self.rear_slip = 0.0

    def set_controls(self, steer_cmd: float, throttle: float) -> None:
        self.steer_cmd = steer_cmd
        self.throttle = throttle

    def substep(self, dt: float) -> None:
        """Apply steering, drive, drag and tyre impulses for ``dt`` seconds, then step the space."""
        k = self._k
        if k is None or k[0] != dt:
            k = self._k = self._constants(dt)
        (_, steer_lim, max_steer, max_drive, max_power, max_brake, max_rev_f, max_rev_v, mu_mg, drag, roll_f, inv_m,
         inv_i, a, b, bf0, br0, vmax2, vmax, f_cap, transfer) = k
        # steering with a rate limit
        steer = self.steer
        target = self.steer_cmd * max_steer
        if target > steer + steer_lim:
            steer += steer_lim
        elif target < steer - steer_lim:
            steer -= steer_lim
        else:
            steer = target
        self.steer = steer

        if _RAW:
            cb = self._cbody
            ang = _lib.cpBodyGetAngle(cb)
            v = _lib.cpBodyGetVelocity(cb)
            vx = v.x
            vy = v.y
            w = _lib.cpBodyGetAngularVelocity(cb)
        else:  # pragma: no cover
            body = self.body
            ang = body.angle
            vx, vy = body.velocity
            w = body.angular_velocity
        c = math.cos(ang)
        s = math.sin(ang)
        v_long = vx * c + vy * s

        # longitudinal force
        th = self.throttle
        f = 0.0
        braking = th == 0.0
        if th > 0.0:
            if v_long < -0.5:  # rolling backwards: brake
                f = th * max_brake
                braking = True
            else:
                f = th * (max_drive if v_long < 1.0 or max_power / v_long > max_drive else max_power / v_long)
        elif th < 0.0:
            if v_long > 0.5:  # rolling forwards: brake
                f = th * max_brake
                braking = True
            elif v_long > -max_rev_v:
                f = th * max_rev_f
        if f > f_cap:
            f = f_cap
        elif f < -f_cap:
            f = -f_cap
        f_used = f
        # resistances (oppose motion)
        f -= drag * v_long * (v_long if v_long > 0.0 else -v_long)
        if v_long > 0.0:
            f -= roll_f
        elif v_long < 0.0:
            f += roll_f
        dv = f * inv_m * dt
        if v_long != 0.0 and (v_long + dv) * v_long < 0.0 and (braking or f_used == 0.0):
            dv = -v_long  # brakes and resistances stop the car, they do not reverse it
        vx += dv * c
        vy += dv * s

        # lateral tyre impulses (front wheel at angle ang+steer, rear along the body)
        grip = f_used / mu_mg
        grip = 1.0 - grip * grip
        grip = math.sqrt(grip) if grip > 0.0 else 0.0
        sf = math.sin(ang + steer)
        cf = math.cos(ang + steer)
        nfx = -sf  # front lateral unit
        nfy = cf
        nrx = -s  # rear lateral unit
        nry = c
        rfx = a * c  # front axle offset
        rfy = a * s
        rrx = -b * c
        rry = -b * s
        # sideways velocities of the axles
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
        # load transfer: braking (f_used < 0) loads the front axle and unloads the rear
        shift = transfer * f_used
        bf = (bf0 - shift) * grip
        br = (br0 + shift) * grip
        if jf > bf or jf < -bf or jr > br or jr < -br:
            jf = bf if jf > bf else (-bf if jf < -bf else jf)
            jr = (-ur - kfr * jf) / krr
            jr = br if jr > br else (-br if jr < -br else jr)
            jf = (-uf - kfr * jr) / kff
            jf = bf if jf > bf else (-bf if jf < -bf else jf)
        # residual sideways sliding of each axle after the (clipped) impulses, m/s
        self.front_slip = uf + kff * jf + kfr * jr
        self.rear_slip = ur + kfr * jf + krr * jr
        vx += (jf * nfx + jr * nrx) * inv_m
        vy += (jf * nfy + jr * nry) * inv_m
        w += (crf * jf + crr * jr) * inv_i

        sp2 = vx * vx + vy * vy
        if sp2 > vmax2:
            r = vmax / math.sqrt(sp2)
            vx *= r
            vy *= r
        if _RAW and not self._fresh:
            _lib.cpBodySetVelocity(cb, (vx, vy))
            _lib.cpBodySetAngularVelocity(cb, w)
            _lib.cpSpaceStep(self._cspace, dt)
        else:  # the public path (also the first step after a reset, which frees removed shapes)
            self.body.velocity = (vx, vy)
            self.body.angular_velocity = w
            self.space.step(dt)
            self._fresh = False

    def _constants(self, dt: float) -> tuple:
        return (dt,) + tyre_constants(self.p, self.friction, dt)

    def read_state(self) -> tuple[float, float, float, float]:
        """``(x, y, heading, signed forward speed)``, read cheaply."""
        if _RAW:
            cb = self._cbody
            pos = _lib.cpBodyGetPosition(cb)
            ang = _lib.cpBodyGetAngle(cb)
            v = _lib.cpBodyGetVelocity(cb)
            return pos.x, pos.y, ang, v.x * math.cos(ang) + v.y * math.sin(ang)
        x, y = self.body.position  # pragma: no cover
        return x, y, self.body.angle, self.speed  # pragma: no cover

    def read_pose_velocity(self) -> tuple[float, float, float, float, float]:
        """``(x, y, heading, vx, vy)``, read cheaply."""
        if _RAW:
            cb = self._cbody
            pos = _lib.cpBodyGetPosition(cb)
            v = _lib.cpBodyGetVelocity(cb)
            return pos.x, pos.y, _lib.cpBodyGetAngle(cb), v.x, v.y
        (x, y), (vx, vy) = self.body.position, self.body.velocity  # pragma: no cover
        return x, y, self.body.angle, vx, vy  # pragma: no cover

    # -- state -------------------------------------------------------------------------
    @property
    def position(self) -> tuple[float, float]:
        x, y = self.body.position
        return x, y

    @property
    def heading(self) -> float:
        return self.body.angle

    @property
    def speed(self) -> float:
        """Signed speed along the car's heading, m/s."""
        vx, vy = self.body.velocity
        a = self.body.angle
        return vx * math.cos(a) + vy * math.sin(a)

    @property
    def skidding(self) -> bool:
        """True when an axle slid sideways by more than 0.5 m/s in the last sub-step."""
        return abs(self.front_slip) > 0.5 or abs(self.rear_slip) > 0.5
