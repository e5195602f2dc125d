"""The Gymnasium environments: ``drivesim/Track-v0`` and ``drivesim/RandomTrack-v0``.

How an env is put together (each piece owns one job):

- :class:`drivesim.config.EnvConfig`: the validated settings (every keyword of ``gymnasium.make``);
- :class:`drivesim.world.World`: the static world of one track (walls, obstacles, the ray query
  space, the contact count), built by :meth:`DriveEnv._build_world` once per track;
- the cars, each a :class:`drivesim.car.Car` with its :class:`drivesim.sensors.RaySensor` and its
  :class:`drivesim.progress.Progress`, created by :meth:`DriveEnv._add_cars`;
- this module: the episode (reset, step, reward, termination, observation, info).

Where new features go:

- more cars (traffic, several controlled cars): :meth:`DriveEnv._add_cars` creates them once per
  world, :meth:`DriveEnv._place_cars` puts them at their start poses at every reset, and
  :meth:`DriveEnv.step` advances them all in its sub-step loop (every car in ``world.space``, so
  one ``space.step`` moves them together; ``world.contacts`` becomes one count per car);
- settings drawn at every reset (domain randomisation): :meth:`DriveEnv._draw_episode_settings`,
  the one place that draws them from ``self.np_random``, *after* the start pose, so that with the
  defaults the random stream and every trajectory stay as they are.

Why this module is long: 60 of its lines are :class:`DriveEnv`'s docstring (the Gymnasium
tables of its spaces, reward, episode end and info) and 40 the module's; the rest is one episode's
reset, step, observation and info, which belong together.
"""

from __future__ import annotations

import collections
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .car import Car, CarParams
from .config import EnvConfig, UnknownSettingError, markdown_table
from .objects import OBJECT_DIMS, ObjectList
from .progress import Progress
from .randomize import track_key
from .route import ROUTE_DIMS, RoutePreview
from .sensors import HIT_CAR, RaySensor
from .tracks import Track, generator
from .traffic import parse_traffic
from .world import CONTACT_KINDS, WALL_RADIUS, World, resolve_track, resolve_traffic

#: the low end of one object's readings in the observation space (what it is reads from 0)
OBJECT_LOW = np.array([0.0] + [-1.0] * (OBJECT_DIMS - 1))

__all__ = ["EnvConfig", "DriveEnv", "RandomTrackEnv", "WALL_RADIUS", "observation_layout"]

#: ``observe_motion`` adds this many readings; their scales (a car turns at most ~3 rad/s)
MOTION_DIMS = 4
MOTION_YAW_RATE = 3.0  # rad/s
MOTION_SIDE_SPEED = 10.0  # m/s
#: ``observe_grip``'s scale: the grip multiplier over this reads [0, 1] (grip above 2x dry is clipped)
GRIP_SCALE = 2.0
#: ``observe_width``'s scale, metres: the widest generated road (14 m) reads 0.7
WIDTH_SCALE = 20.0
#: ``observe_pass_plan``'s scale, metres across
PASS_SHIFT_SCALE = 10.0
#: ``observe_pass_plan``'s traffic rule: the reference driver's options whose pass is a function of the state alone
PASS_PLAN_DRIVER = {"pass_side": "left", "box_line": "margin", "pass_line": "memoryless"}


class DriveEnv(gym.Env):
    """A top-down car on a closed track, driven by steering and throttle, seeing by range rays.

    The car is a pymunk rigid body of a real car's size and mass (4.5 m x 1.8 m, 1400 kg) with
    a bicycle tyre model (lateral grip budget ``mu * friction * m * g``, skids beyond it), drag
    and rolling resistance; see :mod:`drivesim.car`. SI units throughout.

    ## Action space

    ``Box(-1, 1, (2,), float32)``:

    | index | action   | meaning                                                                      |
    |-------|----------|------------------------------------------------------------------------------|
    | 0     | steering | -1 full right ... +1 full left (30 degrees, rate-limited to 90 degrees/s)    |
    | 1     | throttle | +1 full drive; negative brakes while rolling forward, then reverses         |

    Out-of-range actions are clipped; NaN or infinite actions raise ``ValueError``.

    ## Observation space

    ``Box(float32)`` of shape ``(num_rays + 3,)``:

    | index          | observation                                                         | range   |
    |----------------|---------------------------------------------------------------------|---------|
    | 0..num_rays-1  | ray distance / ``ray_range`` (rays over ``fov``, right to left)      | [0, 1]  |
    | num_rays       | signed forward speed / 50 m/s                                       | [-1, 1] |
    | num_rays + 1   | steering angle / 30 degrees                                         | [-1, 1] |
    | num_rays + 2   | heading relative to the track direction / pi (+ = pointing left)    | [-1, 1] |

    ``ray_hit_info`` appends ``2 * num_rays`` values (what each ray hit, a car's closing speed);
    ``observe_motion`` then appends 4: yaw rate / 3 rad/s, sideways velocity / 10 m/s (+ = to
    the left), and the last commanded steering and throttle, each clipped to [-1, 1];
    ``observe_grip`` then appends 1: the tyre grip multiplier in use (``info["friction"]``) / 2,
    clipped to [0, 1], the road-friction estimate of a car's stability control;
    ``observe_route`` then appends ``ROUTE_DIMS`` (14): the lateral offset from the centreline /
    half the width, and the sharpest curvature of the road in each of 13 bands up to 200 m ahead
    (:mod:`drivesim.route`, a navigation map's view of the bends beyond the rays), in [-1, 1];
    ``observe_objects=N`` then appends ``OBJECT_DIMS`` (5) per object for the N nearest boxes and
    cars (:mod:`drivesim.objects`, a perception stack's object list): what it is, the gap along
    the road / ``object_range`` (0: ``ray_range``), its left and right edges from the centreline / half the width, and
    its speed / 50 m/s (an empty slot reads 0, 1, 0, 0, 0);
    ``observe_width`` then appends 1: the road's width / 20 m, clipped to [0, 1] (a map's lane data);
    ``observe_pass_plan`` then appends 1: how far across to move to pass the car ahead / 10 m (+ = left),
    clipped to [-1, 1]: a planner's advice from the cars in sight (``ReferenceDriver.pass_shift`` with
    ``PASS_PLAN_DRIVER``; 0 without traffic or a car to pass).

    ## Reward

    ``progress_reward * (metres of progress along the centreline) / track length`` per step
    (a full lap forward earns ``progress_reward``, default 100; driving backwards earns the
    negative; spinning in place earns about 0), minus ``collision_penalty`` for each new
    contact with a wall or obstacle, minus ``contact_penalty`` for each step that ends touching
    one, minus ``time_penalty`` per step.

    ## Episode end

    * terminated: the car touches a wall or obstacle (if ``terminate_on_collision``, the
      default), or leaves the track corridor / the world (always; counted as a collision);
    * truncated: after ``max_steps`` steps.

    ## Info (at reset and every step)

    ``laps`` (int), ``lap_progress`` (0..1), ``lap_time`` (s, current lap), ``lap_times``
    (list of s), ``collisions`` (int, cumulative), ``speed`` (m/s, signed), ``clearance`` (m,
    approximate distance from the car's outline to the nearest wall/obstacle), ``progress``
    (m along the centreline, signed, cumulative), ``time`` (simulated s), ``track`` (name),
    ``friction`` (the grip multiplier in use).

    A lap counts when the cumulative progress passes another full track length, so driving
    back and forth over the start line never counts a lap.

    ## Arguments

    Every keyword is a field of :class:`drivesim.config.EnvConfig` (all optional, SI units):

{arguments}
    Unknown keywords raise ``TypeError``, bad values :class:`drivesim.config.EnvConfigError`
    (a ``ValueError``) naming the key, bad tracks :class:`drivesim.TrackError`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    #: True for an env that generates a new track at every reset (no ``track`` setting)
    random_track = False

    @classmethod
    def check_settings(cls, kwargs: dict[str, Any]) -> EnvConfig:
        """The validated config of these keyword arguments, checked as the constructor checks
        them (a fixed track loaded, the obstacles and start placed) without building the world."""
        cfg = EnvConfig.from_kwargs(kwargs)
        if not cls.random_track:
            track = resolve_track(cfg)
            resolve_traffic(cfg, track, track.start_pose)
        return cfg

    def __init__(self, **kwargs: Any):
        self.config = cfg = EnvConfig.from_kwargs(kwargs)
        self.metadata = {**type(self).metadata, "render_fps": cfg.policy_hz}
        self.render_mode = cfg.render_mode
        self.car_params = CarParams()
        self.substeps = int(round(cfg.physics_hz / cfg.policy_hz))
        self.dt = 1.0 / cfg.physics_hz
        self.step_dt = self.substeps * self.dt
        self.observation_space, self.action_space = drive_spaces(cfg)
        self._renderer = None
        self.world: World | None = None
        self.track: Track | None = None
        # the episode, in public attributes (the renderer and drivers read them)
        self.time = 0.0  # simulated s since reset
        self.steps = 0
        self.collisions = 0
        self.collisions_by = dict.fromkeys(CONTACT_KINDS, 0)  # the same collisions, by what was hit
        self.trail: list[tuple[float, float]] = []  # car positions (kept only when rendering)
        self.last_rays: list[float] | None = None  # the last observation's rays, fractions of ray_range
        self.randomization: dict[str, Any] = {}  # what randomize drew at the last reset (info["randomization"])
        self._sensor_noise, self._sensor_dropout, self._action_delay = cfg.sensor_noise, cfg.sensor_dropout, cfg.action_delay
        self._needs_reset = True
        self._has_reset = False
        self.pass_plan = None
        if cfg.observe_pass_plan:
            from .driver import ReferenceDriver  # the driver reads envs: imported only where one is planned for

            self.pass_plan = ReferenceDriver(self, **PASS_PLAN_DRIVER)
        if not self.random_track:
            self._build_world(resolve_track(cfg))

    # -- world and cars ------------------------------------------------------------------
    def _build_world(self, track: Track, randomised: bool = False) -> None:
        """The static world on ``track`` (with the settings' obstacles and start applied), and its
        cars; ``randomised``: a world drawn by ``randomize`` from the settings' track, which stays
        the one later draws start from."""
        if not randomised:
            self._base_track = track
        self.world = world = World(track)
        self.track = world.track
        self.obstacles = world.obstacles
        self.space = world.space
        self.ray_space = world.ray_space
        self.contacts = world.contacts
        self._bounds = world.bounds
        self._corridor = world.corridor
        self._clear_max = min(self.config.ray_range, track.width + 5.0)  # clearance is reported up to this
        self._reward_per_m = self.config.progress_reward / track.length
        self._add_cars()
        if self._renderer is not None:
            self._renderer.set_track(track)

    def _add_cars(self) -> None:
        """The cars of this world: the controlled car with its sensor and progress (traffic and
        further controlled cars are created here too)."""
        cfg = self.config
        fr = cfg.friction
        self.car = Car(self.space, self.car_params, friction=fr if not isinstance(fr, tuple) else fr[1], group=1)
        self.sensor = RaySensor(self.ray_space.space, cfg.num_rays, cfg.fov, cfg.ray_range, group=1,
                                nearest_space=self.space, layout=cfg.ray_layout)
        self.progress = Progress(self.track)
        self.route = RoutePreview(self.track) if cfg.observe_route else None
        p = self.car_params
        self.objects = ObjectList(self.track, self.obstacles, self.sensor, cfg.observe_objects, p.length,
                                  p.width, cfg.object_range) if cfg.observe_objects else None
        cars = resolve_traffic(cfg, self.track, self.track.start_pose, self.car_params)
        self._make_fleet(cars)
        self._ray_hit = np.full(cfg.num_rays, -1, dtype=np.int64)  # per ray, the traffic car it sees

    def _make_fleet(self, cars: list) -> None:
        """The traffic layer for ``cars`` (``self.fleet``; None without traffic)."""
        self.fleet = None
        self.__dict__.pop("actor_states", None)
        if cars:
            from .fleet import Fleet  # numba (its import costs ~1 s): only with traffic

            self.fleet = Fleet(self.space, self.track, cars, self.car_params, self.car.friction)
            self.actor_states = self._actor_states  # moving actors for scenarios' metrics and report

    def _set_traffic(self, tables: list[dict[str, Any]]) -> None:
        """Replace the traffic (the settings' or the track file's) with ``tables``, drawn by
        ``randomize`` (spread clear of the start and of each other)."""
        old = self.fleet
        if old is not None:
            for body, shape in zip(old.bodies, old.shapes):
                if body.space is self.space:
                    self.space.remove(body, shape)
        p = self.car_params
        self._make_fleet(parse_traffic(tables, self.track, "randomize.traffic", car_length=p.length,
                                       car_width=p.width, start_pose=self.track.start_pose))

    def _place_cars(self) -> tuple[float, float, float]:
        """Put the cars at their start poses (the controlled car's perturbed by ``start_noise``,
        drawn from ``self.np_random``); returns the controlled car's pose."""
        track = self.track
        x, y, h = track.start_pose
        k = self.config.start_noise
        if k > 0:
            i0, _, _ = track.project(x, y)
            nx, ny = track.normals[i0]
            off = float(self.np_random.uniform(-0.5, 0.5)) * k
            x, y = x + off * nx, y + off * ny
            h += math.radians(float(self.np_random.uniform(-3.0, 3.0)) * k)
        return x, y, h

    def _draw_episode_settings(self) -> None:
        """Settings drawn anew at every reset, from ``self.np_random``: the grip when ``friction``
        is a range, and the world of ``randomize`` (see :mod:`drivesim.randomize`: one draw of
        ``self.np_random`` seeds a generator with the track's name, so that on a held-out
        ``random:SEED`` track the draws follow from SEED and the reset seed)."""
        cfg = self.config
        fr = cfg.friction
        if isinstance(fr, tuple):
            self.car.set_friction(float(self.np_random.uniform(fr[0], fr[1])))
        self._sensor_noise, self._sensor_dropout, self._action_delay = cfg.sensor_noise, cfg.sensor_dropout, cfg.action_delay
        spec = cfg.randomize
        if not spec.active:
            self.randomization = {}
            return
        base = self._base_track
        key = int(self.np_random.integers(0, 2**63))
        drawn = spec.draw(np.random.default_rng([key, track_key(base.name)]), base)
        track = drawn.track.with_obstacles(drawn.obstacle_objects()) if drawn.obstacles else drawn.track
        if track is not self.track:
            self._build_world(track, randomised=True)
        if drawn.traffic is not None:
            self._set_traffic(drawn.traffic)
        if drawn.friction is not None:
            self.car.set_friction(drawn.friction)
        if drawn.sensor_noise is not None:
            self._sensor_noise = drawn.sensor_noise
        if drawn.sensor_dropout is not None:
            self._sensor_dropout = drawn.sensor_dropout
        if drawn.action_delay is not None:
            self._action_delay = drawn.action_delay
        self.randomization = drawn.report(spec, base.width)

    # -- gym API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self.random_track:
            self._build_world(resolve_track(self.config, self._generate_track()))
        x, y, h = self._place_cars()
        start = self.track.start_pose
        self._draw_episode_settings()
        if self.track.start_pose != start:  # an enlarged track (randomize's track_scale): the same offset from its start
            x, y = x - start[0] + self.track.start_pose[0], y - start[1] + self.track.start_pose[1]
        self.car.reset(x, y, h)
        fleet = self.fleet
        if fleet is not None:  # after the car: the fleet finds every body's place in the space
            if fleet.friction != self.car.friction:
                fleet.set_friction(self.car.friction)
            fleet.reset()
            self._decide_traffic(x, y, 0.0)
        contacts = self.contacts
        contacts.clear()
        contacts.touching = 0
        self.progress.reset(x, y)
        if self.objects is not None:
            self.objects.reset()
        if self.pass_plan is not None:
            self.pass_plan.reset()
        self.time = 0.0
        self.steps = 0
        self.collisions = 0
        self.collisions_by = dict.fromkeys(CONTACT_KINDS, 0)
        self._needs_reset = False
        self._has_reset = True
        self.trail = [(x, y)]
        d = self._action_delay
        self._delayed = collections.deque([(0.0, 0.0)] * d) if d > 0 else None
        self._last_command = (0.0, 0.0)
        self.last_rays = None
        obs, clearance = self._observe(x, y, h, 0.0, None)
        return obs, self._info(0.0, clearance)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("drivesim: call reset() before step() (the episode has ended or not begun)")
        steer, throttle = _check_action(action)
        self._last_command = (steer, throttle)
        steer, throttle = self._delay(steer, throttle)
        car = self.car
        car.steer_cmd = steer
        car.throttle = throttle
        contacts = self.contacts
        contacts.clear()
        dt = self.dt
        fleet = self.fleet
        if fleet is None:
            for _ in range(self.substeps):
                car.substep(dt)
        else:  # every traffic car's tyres, then the car's (which steps the space: all move together)
            for _ in range(self.substeps):
                fleet.substep(dt)
                car.substep(dt)
            fleet.sync()
        return self._finish_step(*car.read_state())

    def _delay(self, steer: float, throttle: float) -> tuple[float, float]:
        """The controls that take effect now: these, or with ``action_delay`` the ones given that
        many steps ago (zeros before the first arrive)."""
        if self._delayed is None:
            return steer, throttle
        self._delayed.append((steer, throttle))
        return self._delayed.popleft()

    def _finish_step(self, x: float, y: float, ang: float, speed: float):
        """The step after the physics, from the car's new ``(x, y, heading, speed)``: progress,
        reward, episode end, observation and info (also the batched env's way for the rare
        cases its kernels leave to the env: see :mod:`drivesim._batch`)."""
        car = self.car
        contacts = self.contacts
        fleet = self.fleet
        self.steps += 1
        self.time = self.steps * self.step_dt
        cfg = self.config

        out = not (math.isfinite(x) and math.isfinite(y) and math.isfinite(ang))
        progress = self.progress
        if not out:
            lat = progress.project(x, y)
            b = self._bounds
            out = lat > self._corridor or x < b[0] or y < b[1] or x > b[2] or y > b[3]
        delta = 0.0 if out else progress.advance(self.time)
        hits = contacts.new
        if hits:
            for kind, k in contacts.new_by.items():
                self.collisions_by[kind] += k
        if out:
            if not hits:
                self.collisions_by["off_track"] += 1
            hits = max(hits, 1)
            self._place_safely()
            x, y, ang, speed = car.read_state()
        self.collisions += hits
        reward = self._reward_per_m * delta - cfg.collision_penalty * hits - cfg.time_penalty
        if contacts.touching and cfg.contact_penalty:
            reward -= cfg.contact_penalty
        terminated = bool(out or (hits > 0 and cfg.terminate_on_collision))
        truncated = (not terminated) and self.steps >= cfg.max_steps
        if terminated or truncated:
            self._needs_reset = True
        if self.render_mode is not None:
            trail = self.trail
            trail.append((x, y))
            if len(trail) > 4000:
                del trail[:2000]
        obs, clearance = self._observe(x, y, ang, speed, 0.0 if hits else None)
        if fleet is not None:
            self._decide_traffic(x, y, speed)
        return obs, reward, terminated, truncated, self._info(speed, clearance)

    def _decide_traffic(self, x: float, y: float, speed: float) -> None:
        """The traffic's controls for the next step, reacting to the car too."""
        fleet = self.fleet
        s, d = fleet.locate(0, x, y)
        fleet.decide(self.step_dt, ((s, d, speed),))

    def _place_safely(self) -> None:
        """After a non-finite state or an escape from the track: put the car back on the
        centreline at its last known position, stopped (the episode then terminates)."""
        x, y, h = self.track.point_at(self.progress.s)
        body = self.car.body
        body.position = (x, y)
        body.angle = h
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(body)

    def _observe(self, x: float, y: float, ang: float, speed: float, clearance: float | None):
        cfg = self.config
        sensor = self.sensor
        details = None
        if self.fleet is None and not cfg.ray_hit_info:
            rays = sensor.cast_fractions(x, y, ang)
        else:  # the walls' readings, lowered where a traffic car is nearer; what each ray hit
            arr, kinds = sensor.cast_with_kinds(x, y, ang, cfg.ray_hit_info)
            details = self._ray_cars(x, y, ang, arr, kinds)
            rays = arr.tolist()
        if self._sensor_noise > 0.0 or self._sensor_dropout > 0.0:
            rays = self._noisy(np.asarray(rays), details).tolist()
        self.last_rays = rays
        obs = car_observation(rays, speed, self.car.steer, ang - self.progress.track_heading, self.car.p)
        if cfg.ray_hit_info:
            obs = np.concatenate([obs, details.ravel().astype(np.float32)])
        if cfg.observe_motion:
            obs = np.concatenate([obs, self._motion(ang)])
        if cfg.observe_grip:
            obs = np.concatenate([obs, np.array([min(self.car.friction / GRIP_SCALE, 1.0)], np.float32)])
        if self.route is not None:
            obs = np.concatenate([obs, self.route.readings(self.progress.segment, self.progress.s, x, y)])
        if self.objects is not None:
            obs = np.concatenate([obs, self.objects.readings(self.progress.s, x, y, self.fleet, self.np_random,
                                                             self._sensor_noise, self._sensor_dropout)])
        if cfg.observe_width:
            obs = np.concatenate([obs, np.array([min(self.track.width / WIDTH_SCALE, 1.0)], np.float32)])
        if self.pass_plan is not None:
            shift = self.pass_plan.pass_shift() / PASS_SHIFT_SCALE
            obs = np.concatenate([obs, np.array([max(-1.0, min(1.0, shift))], np.float32)])
        if clearance is None:
            clearance = self._clearance(x, y, ang)
        return obs, clearance

    def _motion(self, ang: float) -> np.ndarray:
        """``observe_motion``'s readings: yaw rate, sideways velocity, the last command."""
        body = self.car.body
        vx, vy = body.velocity
        side = -vx * math.sin(ang) + vy * math.cos(ang)  # + = sliding to the left
        out = np.array([body.angular_velocity / MOTION_YAW_RATE, side / MOTION_SIDE_SPEED, *self._last_command])
        return np.clip(out, -1.0, 1.0).astype(np.float32)

    def _noisy(self, arr: np.ndarray, details: np.ndarray | None = None) -> np.ndarray:
        """The ray readings ``arr`` (fractions) with this episode's sensor noise and dropout, drawn
        from ``self.np_random`` (a dropped ray reads 1 and its ``details`` 0)."""
        noise, dropout = self._sensor_noise, self._sensor_dropout
        if noise > 0.0:
            arr = np.clip(arr + self.np_random.normal(0.0, noise / self.config.ray_range, arr.shape), 0.0, 1.0)
        if dropout > 0.0:
            dropped = self.np_random.random(arr.shape) < dropout
            arr = np.where(dropped, 1.0, arr)
            if details is not None:
                details[:, dropped] = 0.0
        return arr

    def _ray_cars(self, x: float, y: float, ang: float, frac: np.ndarray, kinds: np.ndarray) -> np.ndarray | None:
        """Lower the rays' readings ``frac`` where a traffic car is nearer than the walls;
        with ``ray_hit_info``, returns ``(2, num_rays)``: each ray's hit kind / 3 and a car's
        closing speed / 50 m/s."""
        fleet = self.fleet
        sensor = self.sensor
        if fleet is not None:
            hit = self._ray_hit
            hit.fill(-1)
            fleet.cast_rays(x, y, ang, sensor.dirs, sensor.ray_range, frac, hit)
        if not self.config.ray_hit_info:
            return None
        details = np.zeros((2, sensor.num_rays))
        details[0] = kinds / 3.0
        if fleet is not None and (hit >= 0).any():
            k = np.flatnonzero(hit >= 0)
            j = hit[k]
            details[0, k] = HIT_CAR / 3.0
            vx, vy = self.car.body.velocity
            wa = sensor.angles[k] + ang
            closing = (vx - fleet.vx[j]) * np.cos(wa) + (vy - fleet.vy[j]) * np.sin(wa)
            details[1, k] = np.clip(closing / self.car.p.max_speed, -1.0, 1.0)
        return details

    def _clearance(self, x: float, y: float, ang: float) -> float:
        return outline_clearance(self.sensor, self.car.p, x, y, ang, self._clear_max)

    def _info(self, speed: float, clearance: float) -> dict[str, Any]:
        progress = self.progress
        info = {
            "laps": progress.laps,
            "lap_progress": progress.lap_progress(),
            "lap_time": round(self.time - progress.lap_start, 6),
            "lap_times": list(progress.lap_times),
            "collisions": self.collisions,
            "speed": speed,
            "clearance": clearance,
            "progress": progress.distance,
            "time": round(self.time, 6),
            "track": self.track.name,
            "friction": self.car.friction,
            "randomization": dict(self.randomization),
            "collisions_by": dict(self.collisions_by),
        }
        if self.fleet is not None:
            info.update(self._traffic_info())
        return info

    def _traffic_info(self) -> dict[str, float]:
        """The nearest traffic car's gap to the car (outline to outline, m) and
        the time to collision at the present closing speed (s; inf when not closing)."""
        fleet = self.fleet
        x, y, ang, vx, vy = self.car.read_pose_velocity()
        _, gap, closing = fleet.nearest(x, y, ang, vx, vy)
        return {"car_gap": gap, "car_ttc": gap / closing if closing > 1e-6 else math.inf}

    # -- rendering ---------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("drivesim: render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if not self._has_reset:
            raise gym.error.ResetNeeded("drivesim: call reset() before render()")
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self.config.render_size, self.config.render_view)
            self._renderer.set_track(self.track)
        return self._renderer.draw(self)

    def close(self):
        self._renderer = None

    # -- convenience -------------------------------------------------------------------
    def _actor_states(self) -> np.ndarray:
        """The traffic cars as rows ``[x, y, heading, vx, vy, length, width]`` (m, rad, m/s),
        shape ``(N, 7)``: what ``scenarios``' time to collision reads, as ``env.actor_states()``
        (an env has that method only when it has traffic: see :meth:`_add_cars`)."""
        fleet = self.fleet
        p = fleet.p
        return np.column_stack([fleet.x, fleet.y, fleet.angle, fleet.vx, fleet.vy, np.full(fleet.n, p.length),
                                np.full(fleet.n, p.width)])

    @property
    def car_state(self) -> dict[str, float]:
        """``x, y, heading`` (rad), ``speed`` (m/s, signed), ``steer`` (rad) of the car."""
        car = self.car
        x, y = car.body.position
        return {"x": x, "y": y, "heading": car.body.angle, "speed": car.speed, "steer": car.steer}


if DriveEnv.__doc__:  # the keyword table has one owner: EnvConfig's fields
    DriveEnv.__doc__ = DriveEnv.__doc__.replace("{arguments}", "\n".join(
        "    " + line for line in markdown_table().splitlines()) + "\n")


class ActionError(ValueError):
    """An action that is not two finite real numbers ``[steering, throttle]``."""

    def __init__(self, action: Any, problem: str):
        self.action = action
        super().__init__(f"drivesim: action must be {problem}, got {action!r}")


def drive_spaces(cfg: EnvConfig) -> tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces of a car with ``cfg``'s rays (the tables in :class:`DriveEnv`)."""
    layout = observation_layout(cfg)
    low = -np.ones(max(part.stop for part in layout.values()))
    for name in ("rays", "grip", "width"):  # these read from 0
        if name in layout:
            low[layout[name]] = 0.0
    if "ray_hit_info" in layout:  # what each ray hit reads from 0, a car's closing speed from -1
        low[layout["ray_hit_info"].start:layout["ray_hit_info"].start + cfg.num_rays] = 0.0
    if "objects" in layout:
        low[layout["objects"]] = np.tile(OBJECT_LOW, cfg.observe_objects)
    low = low.astype(np.float32)
    high = np.ones(len(low), dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32), spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


def observation_layout(cfg: EnvConfig) -> dict[str, slice]:
    """Where each block of readings sits in the observation of ``cfg`` (in order; only those it has):
    ``rays``, ``car`` (speed, steering, heading), ``ray_hit_info``, ``motion``, ``grip``, ``route``,
    ``objects``, ``width``, ``pass_plan``."""
    n = cfg.num_rays
    sizes = [("rays", n), ("car", 3), ("ray_hit_info", 2 * n if cfg.ray_hit_info else 0),
             ("motion", MOTION_DIMS if cfg.observe_motion else 0), ("grip", int(cfg.observe_grip)),
             ("route", ROUTE_DIMS if cfg.observe_route else 0), ("objects", cfg.observe_objects * OBJECT_DIMS),
             ("width", int(cfg.observe_width)), ("pass_plan", int(cfg.observe_pass_plan))]
    layout, start = {}, 0
    for name, size in sizes:
        if size:
            layout[name] = slice(start, start + size)
            start += size
    return layout


def car_observation(rays: list[float], speed: float, steer: float, rel_heading: float, p: CarParams) -> np.ndarray:
    """A car's observation: its rays (fractions of the range), then its speed, steering angle
    and heading relative to the track (``rel_heading``, rad, any turn), each scaled to [-1, 1]."""
    rel = (rel_heading + math.pi) % (2 * math.pi) - math.pi
    v = speed / p.max_speed
    v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    st = steer / p.max_steer
    st = -1.0 if st < -1.0 else (1.0 if st > 1.0 else st)
    h = rel / math.pi
    h = -1.0 if h < -1.0 else (1.0 if h > 1.0 else h)
    rays.append(v)
    rays.append(st)
    rays.append(h)
    obs = np.array(rays, dtype=np.float32)
    del rays[-3:]
    return obs


def outline_clearance(sensor: RaySensor, p: CarParams, x: float, y: float, ang: float, lim: float) -> float:
    """Approximate distance from the outline of a car at ``(x, y, ang)`` to the nearest wall or
    obstacle, up to ``lim``: the nearest point's distance from the centre minus the car's
    half-extent towards it."""
    d, px, py = sensor.nearest(x, y, lim)
    if d >= lim:
        return lim
    ux, uy = px - x, py - y
    nrm = math.sqrt(ux * ux + uy * uy)
    if nrm > 1e-9:
        c = math.cos(ang)
        s = math.sin(ang)
        ul = (ux * c + uy * s) / nrm
        ut = (-ux * s + uy * c) / nrm
        hsupport = (ul if ul > 0 else -ul) * p.length * 0.5 + (ut if ut > 0 else -ut) * p.width * 0.5
    else:
        hsupport = 0.0
    return d - hsupport if d > hsupport else 0.0


def _check_action(action) -> tuple[float, float]:
    """``(steering, throttle)`` clipped to [-1, 1]; a malformed (a dict, strings, complex
    numbers, another length) or non-finite action raises ActionError (a ValueError)."""
    try:
        a = action if isinstance(action, np.ndarray) else np.asarray(action)
    except (TypeError, ValueError):  # ragged nesting
        raise ActionError(action, "an array of 2 real numbers [steering, throttle]") from None
    if a.dtype.kind not in "biuf":
        kind = {"c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects"}.get(a.dtype.kind, a.dtype.name)
        raise ActionError(action, f"an array of 2 real numbers [steering, throttle], not {kind}")
    if a.size != 2:
        raise ActionError(action, f"2 elements [steering, throttle], not {a.size}")
    steer = float(a.flat[0])
    throttle = float(a.flat[1])
    if not (math.isfinite(steer) and math.isfinite(throttle)):
        raise ActionError(action, "finite")
    steer = -1.0 if steer < -1.0 else (1.0 if steer > 1.0 else steer)
    throttle = -1.0 if throttle < -1.0 else (1.0 if throttle > 1.0 else throttle)
    return steer, throttle


class RandomTrackEnv(DriveEnv):
    """``drivesim/RandomTrack-v0``: :class:`DriveEnv` on a newly generated track at every
    reset, from a generator seed drawn from ``self.np_random`` in ``track_seed_range``
    (default ``[0, 1_000_000)``; held-out evaluation uses ``Track-v0`` with
    ``track="random:SEED"`` and SEED >= 1_000_000). The current seed is ``env.track_seed``, and
    ``env.track.name`` (``"random:SEED"``, ``"switchback:SEED"`` or ``"fast:SEED"``) says which generator
    (``track_generator``) drew it.
    """

    random_track = True

    @classmethod
    def check_settings(cls, kwargs: dict[str, Any]) -> EnvConfig:
        if "track" in kwargs:
            raise UnknownSettingError("track", kwargs["track"], "not accepted (a new track is generated at every reset)",
                                      "drivesim/RandomTrack-v0: 'track' is not accepted (a new track is generated at "
                                      "every reset); use drivesim/Track-v0 with track='random:SEED' for a fixed one")
        return super().check_settings(kwargs)

    def __init__(self, **kwargs: Any):
        self.check_settings(kwargs)
        super().__init__(**kwargs)
        self.track_seed = None
        lo, _ = self.config.track_seed_range
        first = generator(self.config.track_generator[0][0])
        self._build_world(resolve_track(self.config, first(lo)))  # a world to stand on before the first reset

    def _generate_track(self) -> Track:
        """This reset's track: a generator (drawn only when ``track_generator`` mixes several, so
        that one generator alone draws the seeds it always has), then its seed."""
        kinds = self.config.track_generator
        kind = kinds[0][0]
        if len(kinds) > 1:
            weights = np.array([w for _, w in kinds])
            kind = kinds[int(self.np_random.choice(len(kinds), p=weights / weights.sum()))][0]
        lo, hi = self.config.track_seed_range
        self.track_seed = int(self.np_random.integers(lo, hi))
        return generator(kind)(self.track_seed)
