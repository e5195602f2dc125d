"""A classical reference driver: pure pursuit on the centreline with curvature-based speed
control, steering around obstacles. It proves tracks drivable and gives a lap-time baseline.

With traffic (:mod:`drivesim.traffic`) it follows a slower car ahead by the IDM law at a safe
gap, and passes it on the side with room where the road is wide enough (the other cars'
positions are read from the env's fleet, as a driver with eyes would see them).

    env = gymnasium.make("drivesim:drivesim/Track-v0", track="oval")
    driver = drivesim.ReferenceDriver(env)
    obs, info = env.reset(seed=0)
    driver.reset()
    obs, reward, terminated, truncated, info = env.step(driver(obs))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from .car import G
from .passing import LEFT_BIAS, TrafficPlanner
from .polyline import vertex_curvature
from .tracks import Track

__all__ = ["ReferenceDriver", "ExpertLabels", "EXPERT_KEY", "BOX_SIDES", "BOX_LINES", "PASS_SIDES", "PASS_LINES",
           "CAR_BRAKINGS", "LEFT_BIAS", "SIDE_CHOICE_DISTANCE"]

#: ``ReferenceDriver(box_side=...)``'s choices
BOX_SIDES = ("room", "keep")
#: ``ReferenceDriver(box_line=...)``'s choices
BOX_LINES = ("gap", "margin")
#: ``ReferenceDriver(pass_side=...)``'s choices
PASS_SIDES = ("near", "left")
#: ``ReferenceDriver(pass_line=...)``'s choices
PASS_LINES = ("fixed", "tracking", "memoryless")
#: ``ReferenceDriver(car_braking=...)``'s choices
CAR_BRAKINGS = ("idm", "held")
#: box_side="keep" chooses a box's side this far before it (m along the road): the default
#: ``ray_range``, where the object list (``observe_objects``) first shows it
SIDE_CHOICE_DISTANCE = 50.0


@dataclass(frozen=True)
class _Box:
    """A box in the planned path's way: its extent along the road (m, unwrapped), the centre of its
    extent across it, and the path's offset beside it on the side with more room, left and right."""

    s_lo: float
    s_hi: float
    centre: float
    room: float
    left: float
    right: float
    both_fit: bool  # the car fits beside it with its margin on either side

#: the info key under which :class:`ExpertLabels` gives the reference driver's action (the one
#: ``agents.imitation`` reads; the simulator imports nothing from agents, so it is spelled twice)
EXPERT_KEY = "expert_action"
#: where :class:`ExpertLabels` says whether a box or a car shaped that action (``ReferenceDriver.hazard``)
HAZARD_KEY = "expert_hazard"


class ReferenceDriver:
    """Pure pursuit + speed control, reading the (possibly wrapped) env's car and track.

    Args:
        env: a drivesim env (``env.unwrapped`` must be a :class:`drivesim.env.DriveEnv`).
        lat_accel: fraction of the grip budget ``mu * friction * g`` used in corners.
        brake_accel: fraction of it used when braking for a corner.
        max_speed: speed cap, m/s.
        lookahead: ``(base m, s, min m, max m)``: lookahead = clip(base + s * speed, min, max).
        obstacle_margin: wanted gap between the car's side and a box it steers round, m.
        pass_gap: wanted gap between the car's side and a car it passes, m.
        box_side: which side of a box it passes where both sides have room. ``"room"``: the side
            with more room, planned with the lap. ``"keep"``: the side of the box's centre the car
            is on when it comes within ``SIDE_CHOICE_DISTANCE`` of the box. For labels: a student
            reading noisy box positions cannot tell the sides' room apart for a box near the centreline,
            and fitted to both it may drive between them, into the box; its own place it reads exactly.
            bench/RESULTS.md measures what it gains ("Which side of a box") and finds noise is not
            the whole cause ("A tracked object list").
        box_line: how far across its path moves beside a box in its way. ``"gap"``: to the middle of
            the gap between the box and the wall (or just its margin from the box, if the gap is narrow).
            ``"margin"``: just ``obstacle_margin`` from the box, no further. For labels: with "gap", a box
            a few cm nearer the path than the margin moves the path metres across, and a box a few cm
            further out not at all, so a student that cannot place it to the cm is fitted to both and
            swerves half-way; with "margin" the path moves as much as the box comes in.
        pass_side: which side of a car it passes where both sides have room and are clear. ``"near"``:
            the side nearer its own place across the road. ``"left"``: the left (+ offset), as drivers
            overtake, unless the right is ``LEFT_BIAS`` m nearer. For labels: right behind a car "near"
            flips with a few cm of its own offset, and a student fitted to both sides drives between
            them, into the car; "left" flips only where it is 0.75 m right of the car's line.
        pass_line: where it drives beside a car it passes. ``"fixed"``: the line chosen when it decided
            to pass (the car's place across the road then, and the path's offset there), kept until it
            has passed. ``"tracking"``: the same gap beside the car wherever the car is now. For labels:
            with "fixed" the label depends on where the car and the path were when the pass was chosen,
            which the observation no longer shows; with "tracking" it is a function of the car's place now.
            ``"memoryless"``: whether to pass as well, at every step from the state alone: a car on the
            planned path or the car's line, slower than the planned speed there and in sight, is passed from
            90 m ahead until it is a car's length and 4 m behind (a student slowed behind a car is labelled
            to pass it, as the reference at its own speed would).
        car_braking: how hard it brakes for a car it follows. ``"idm"``: as the IDM asks, up to full
            braking. ``"held"``: no harder than ``brake_accel``'s share of the grip, as for a corner: full
            braking in a bend unloads the rear tyres and spins the car (bench/RESULTS.md, "A pass the
            student is told": the memoryless pass of ``traffic-generated-mixed`` slides into the wall).

    ``driver(obs) -> np.ndarray`` of shape (2,), float32 (the observation is not used: the
    driver reads the car's state from the env); ``driver.reset()`` forgets the last position.
    After each call ``driver.hazard`` says whether a box or a car shaped that action: its path is
    moved across for a box within the lookahead, or it follows, passes or moves back after passing a car.
    """

    def __init__(self, env, lat_accel: float = 0.75, brake_accel: float = 0.55, max_speed: float = 40.0,
                 lookahead: tuple[float, float, float, float] = (3.0, 0.45, 5.0, 22.0), obstacle_margin: float = 1.5,
                 pass_gap: float = 1.6, box_side: str = "room", box_line: str = "gap",
                 pass_side: str = "near", pass_line: str = "fixed", car_braking: str = "idm"):
        for name, value in (("obstacle_margin", obstacle_margin), ("pass_gap", pass_gap)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ReferenceDriver: {name}={value!r} must be a number of metres >= 0")
        for name, value in (("lat_accel", lat_accel), ("brake_accel", brake_accel)):
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise ValueError(f"ReferenceDriver: {name}={value!r} must be a share of the grip budget in (0, 1]")
        if box_side not in BOX_SIDES:
            raise ValueError(f"ReferenceDriver: box_side={box_side!r} must be one of {', '.join(map(repr, BOX_SIDES))}")
        if box_line not in BOX_LINES:
            raise ValueError(f"ReferenceDriver: box_line={box_line!r} must be one of {', '.join(map(repr, BOX_LINES))}")
        if pass_side not in PASS_SIDES:
            raise ValueError(f"ReferenceDriver: pass_side={pass_side!r} must be one of "
                             f"{', '.join(map(repr, PASS_SIDES))}")
        if pass_line not in PASS_LINES:
            raise ValueError(f"ReferenceDriver: pass_line={pass_line!r} must be one of "
                             f"{', '.join(map(repr, PASS_LINES))}")
        if car_braking not in CAR_BRAKINGS:
            raise ValueError(f"ReferenceDriver: car_braking={car_braking!r} must be one of "
                             f"{', '.join(map(repr, CAR_BRAKINGS))}")
        self.car_braking = car_braking
        self.box_side = box_side
        self.box_line = box_line
        self._boxes: list[_Box] = []
        self._sides: dict[int, float] = {}  # box_side="keep": box index -> the target offset chosen
        self._two_sided = 0  # how many of the boxes have room on both sides (box_side="keep" chooses those)
        self.env = env
        self.obstacle_margin = float(obstacle_margin)
        self.lat_accel = lat_accel
        self.brake_accel = brake_accel
        self.max_speed = max_speed
        self.lookahead = lookahead
        self._track: Track | None = None
        self._obstacles: list | None = None
        self._friction: float | None = None
        self._idx = None
        self._traffic = TrafficPlanner(side_gap=float(pass_gap), prefer_left=pass_side == "left",
                                       pass_line=pass_line)
        self.hazard = False

    @property
    def _sim(self):
        return self.env.unwrapped

    @property
    def traffic(self) -> TrafficPlanner:
        """Its traffic rules' state: the car it is passing (``passing``, -1: none), on which ``side``, the
        ``target`` and present ``shift`` across (what bench tools trace and label by)."""
        return self._traffic

    def reset(self) -> None:
        self._idx = None
        self._traffic.reset()
        if self._sides:  # a new episode chooses its sides again: plan afresh at the next call
            self._track = None

    # -- planning ----------------------------------------------------------------------
    def _plan(self) -> None:
        sim = self._sim
        track: Track = sim.track
        self._track = track
        self._obstacles = list(sim.obstacles)
        car = sim.car.p
        L = track.length
        hw = track.half_width
        need = car.width / 2 + self.obstacle_margin
        self._boxes = []
        for ob in self._obstacles:
            corners = ob.corners()
            ss, ls = [], []
            for cx, cy in corners:
                _, sc, lc = track.project(cx, cy)
                ss.append(sc)
                ls.append(lc)
            ss = np.unwrap(np.array(ss) * (2 * np.pi / L)) * (L / (2 * np.pi))
            s_lo, s_hi = ss.min(), ss.max()
            l_lo, l_hi = min(ls), max(ls)
            if l_lo > need or l_hi < -need or l_lo > hw or l_hi < -hw:
                continue  # clear of the centreline path
            left_gap = hw - l_hi
            right_gap = l_lo + hw
            if self.box_line == "margin":
                left, right = l_hi + need, l_lo - need
            else:
                left = max(min(l_hi + left_gap / 2, hw - need), l_hi + need)
                right = min(max(l_lo - right_gap / 2, -hw + need), l_lo - need)
            both_fit = l_hi + need <= hw - need and l_lo - need >= -hw + need
            self._boxes.append(_Box(s_lo, s_hi, (l_lo + l_hi) / 2, left if left_gap >= right_gap else right, left,
                                    right, both_fit))
        self._sides = {}
        self._two_sided = sum(box.both_fit for box in self._boxes)
        self._friction = sim.car.friction
        self._build_path()

    def _build_path(self) -> None:
        """The planned path (the centreline, moved across round the boxes) and its speeds."""
        sim = self._sim
        track = self._track
        car = sim.car.p
        n = len(track.centerline)
        s = track.cum_s[:-1]
        L = track.length
        offset = np.zeros(n)
        for k, box in enumerate(self._boxes):
            if self.box_side == "keep" and box.both_fit:
                target = self._sides.get(k)
                if target is None:
                    continue  # not chosen yet: the car is still far from it
            else:
                target = box.room
            s_lo, s_hi = box.s_lo, box.s_hi
            ramp = 25.0
            for i in range(n):
                ds_lo = (s[i] - (s_lo - 4.0) + L / 2) % L - L / 2  # signed distance past the start
                ds_hi = (s[i] - (s_hi + 4.0) + L / 2) % L - L / 2
                if ds_lo >= 0 and ds_hi <= 0:
                    w = 1.0
                elif -ramp < ds_lo < 0:
                    w = 0.5 - 0.5 * math.cos(math.pi * (ds_lo + ramp) / ramp)
                elif 0 < ds_hi < ramp:
                    w = 0.5 + 0.5 * math.cos(math.pi * ds_hi / ramp)
                else:
                    continue
                if abs(target * w) > abs(offset[i]):
                    offset[i] = target * w
        path = track.centerline + track.normals * offset[:, None]
        self._path = path
        self._offset = offset.tolist()
        self._nx = track.normals[:, 0].tolist()
        self._ny = track.normals[:, 1].tolist()
        self._px = path[:, 0].tolist()
        self._py = path[:, 1].tolist()
        d = np.roll(path, -1, axis=0) - path
        seg = np.hypot(d[:, 0], d[:, 1])
        self._seg = seg.tolist()
        # curvature-limited speeds, smoothed, then a backward braking pass (twice round)
        k = np.abs(vertex_curvature(path))
        k = np.maximum.reduce([np.roll(k, j) for j in range(-3, 4)])
        mu = car.mu * self._friction
        a_lat = self.lat_accel * mu * G
        a_brk = self.brake_accel * mu * G
        v = np.minimum(np.sqrt(a_lat / np.maximum(k, 1e-6)), self.max_speed)
        for _ in range(2):
            for i in range(n - 1, -1, -1):
                j = (i + 1) % n
                v[i] = min(v[i], math.sqrt(v[j] ** 2 + 2 * a_brk * seg[i]))
        self._v = v.tolist()
        self._n = n

    def _choose_sides(self, i: int, x: float, y: float) -> None:
        """box_side="keep": each box with room on both sides that is now within
        SIDE_CHOICE_DISTANCE ahead (or alongside) is passed on the side of its centre the car is
        on; the path is planned again with it."""
        track = self._track
        L = track.length
        s_car = float(track.cum_s[i])
        cx, cy = track.centerline[i]
        nx, ny = track.normals[i]
        lateral = (x - cx) * nx + (y - cy) * ny
        chose = False
        for k, box in enumerate(self._boxes):
            if not box.both_fit or k in self._sides:
                continue
            ahead = (box.s_lo - s_car) % L
            if ahead <= SIDE_CHOICE_DISTANCE or ahead >= L - (box.s_hi - box.s_lo) - 4.0:
                self._sides[k] = box.left if lateral >= box.centre else box.right
                chose = True
        if chose:
            self._build_path()

    def _nearest(self, x: float, y: float) -> int:
        px, py, n = self._px, self._py, self._n
        if self._idx is None:
            d = np.hypot(self._path[:, 0] - x, self._path[:, 1] - y)
            return int(np.argmin(d))
        best, bi = 1e18, self._idx
        for j in range(self._idx - 3, self._idx + 12):
            i = j % n
            d = (px[i] - x) ** 2 + (py[i] - y) ** 2
            if d < best:
                best, bi = d, i
        if best > 100.0:  # more than 10 m off: the env was reset without driver.reset()
            d = np.hypot(self._path[:, 0] - x, self._path[:, 1] - y)
            return int(np.argmin(d))
        return bi

    def _locate(self) -> tuple[int, float, float]:
        """The planned path's point nearest the car, and the car's place: ``(i, x, y)``; planned
        afresh when the track, grip or boxes changed (a new episode)."""
        sim = self._sim
        if sim.track is not self._track or sim.car.friction != self._friction or list(sim.obstacles) != self._obstacles:
            self._plan()
            self._idx = None
        x, y = sim.car.body.position
        i = self._nearest(x, y)
        self._idx = i
        if self.box_side == "keep" and len(self._sides) < self._two_sided:
            self._choose_sides(i, x, y)
        return i, x, y

    def pass_shift(self) -> float:
        """How far beside its planned path (m, + = left) the driver would now steer to pass a car:
        the traffic rule's part of its next action (0 without traffic), advancing the traffic rule
        as a call does. With ``pass_line="memoryless"`` a function of the state alone, so that an
        env can show it to a policy (``observe_pass_plan``)."""
        sim = self._sim
        i, x, y = self._locate()
        if getattr(sim, "fleet", None) is None:
            return 0.0
        return self._traffic(sim, self, i, x, y, sim.car.speed)[0]

    # -- acting ------------------------------------------------------------------------
    def __call__(self, obs=None) -> np.ndarray:
        sim = self._sim
        i, x, y = self._locate()
        car = sim.car
        p = car.p
        h = car.body.angle
        v = car.speed
        c, s = math.cos(h), math.sin(h)
        base, per_s, lo, hi = self.lookahead
        ld = min(max(base + per_s * abs(v), lo), hi)
        # rear axle
        rx, ry = x - p.cg_to_rear * c, y - p.cg_to_rear * s
        n = self._n
        j = i
        acc = 0.0
        offset = self._offset
        box_near = offset[i] != 0.0
        while acc < ld:
            acc += self._seg[j]
            j = (j + 1) % n
            box_near = box_near or offset[j] != 0.0
            if j == i:
                break
        fleet = getattr(sim, "fleet", None)
        shift = accel = None
        if fleet is not None:
            shift, accel = self._traffic(sim, self, i, x, y, v)
            reversing = self._traffic.reversing  # boxed in behind a car it turned out round too late
        self.hazard = bool(box_near or shift or accel is not None)
        if shift:  # beside the planned path, to pass a car
            tx, ty = self._px[j] + shift * self._nx[j] - rx, self._py[j] + shift * self._ny[j] - ry
        else:
            tx, ty = self._px[j] - rx, self._py[j] - ry
        alpha = math.atan2(-tx * s + ty * c, tx * c + ty * s)
        dist = math.hypot(tx, ty)
        delta = math.atan2(2.0 * p.wheelbase * math.sin(alpha), max(dist, 1e-3))
        steer = max(-1.0, min(1.0, delta / p.max_steer))
        if fleet is not None and reversing:  # back up straight, for room to turn out
            return np.array([0.0, -0.5], dtype=np.float32)
        # speed target: the slowest planned speed over the next ~0.6 s
        horizon = max(4.0, 0.6 * abs(v))
        vt = self._v[i]
        j, acc = i, 0.0
        while acc < horizon:
            acc += self._seg[j]
            j = (j + 1) % n
            vt = min(vt, self._v[j])
        throttle = max(-1.0, min(1.0, 0.6 * (vt - v)))
        if accel is not None:  # following a car: the IDM's acceleration towards vt, as a throttle
            from ._fleet_kernels import idm  # numba: imported only with traffic
            # wait far enough behind a (nearly) stopped car to steer round it later; edging out
            # round the car being passed: creep closer to it (the gap less the room the car
            # needs to finish moving across)
            gap, closing, lead_speed, edging_out = accel
            s0 = 0.8 if edging_out else (10.0 if lead_speed < 2.0 else 3.0)
            a = idm(v, vt, gap, closing, 0.3 if edging_out else 0.9, s0, 3.0, 3.0)
            if self.car_braking == "held":
                a = max(a, -self.brake_accel * p.mu * self._friction * G)
            force = a * p.mass
            follow = force / p.max_drive_force if a >= 0 else (force / p.max_brake_force if v > 0.5 else 0.0)
            throttle = max(-1.0, min(throttle, follow))
        return np.array([steer, throttle], dtype=np.float32)


class ExpertLabels(gym.Wrapper):
    """``info["expert_action"]``: the reference driver's action for the observation just
    returned, at reset and at every step that does not end the episode. The labels of DAgger
    (``agents.imitation``) computed in the env's own process, so that a vector env of worker
    processes (``gymnasium.vector.AsyncVectorEnv``) labels its sub-envs in parallel. The driver
    is called exactly where an in-process expert would be: once per observation, reset with
    each episode, so the labels are the same. ``info["expert_hazard"]``: its ``hazard`` with each label."""

    def __init__(self, env: gym.Env, **driver_kwargs):
        super().__init__(env)
        self.driver = ReferenceDriver(env, **driver_kwargs)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.driver.reset()
        info[EXPERT_KEY] = self.driver(obs)
        info[HAZARD_KEY] = self.driver.hazard
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not (terminated or truncated):  # the episode's last observation is never labelled
            info[EXPERT_KEY] = self.driver(obs)
            info[HAZARD_KEY] = self.driver.hazard
        return obs, reward, terminated, truncated, info
