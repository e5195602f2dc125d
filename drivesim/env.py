"""The Gymnasium environments: ``drivesim/Track-v0`` and ``drivesim/RandomTrack-v0``."""

from __future__ import annotations

import collections
import dataclasses
import math
import os
from dataclasses import dataclass, fields
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from .car import CAT_OBSTACLE, CAT_WALL, COLL_CAR, COLL_STATIC, Car, CarParams
from .sensors import RaySensor
from .tracks import Track, check_start, generate_track, load_track, parse_obstacles, parse_start, simplify_closed

try:  # pymunk's cffi binding, for building thousands of static shapes quickly
    from pymunk._chipmunk_cffi import ffi as _ffi, lib as _lib

    _RAW = all(hasattr(_lib, f) for f in ("cpShapeSetFriction", "cpShapeSetElasticity", "cpShapeSetCollisionType",
                                          "cpShapeSetFilter", "cpSegmentShapeNew", "cpPolyShapeNewRaw",
                                          "cpSpaceAddShape", "cpSpaceRemoveShape", "cpShapeFree", "cpShapeGetSpace"))
except Exception:  # pragma: no cover
    _RAW = False

__all__ = ["EnvConfig", "DriveEnv", "RandomTrackEnv", "WALL_RADIUS"]


class _QuerySpace:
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
            for sh in self._raw:
                if _lib.cpShapeGetSpace(sh) != _ffi.NULL:
                    _lib.cpSpaceRemoveShape(_lib.cpShapeGetSpace(sh), sh)
                _lib.cpShapeFree(sh)
            self._raw = []
        except Exception:  # pragma: no cover (interpreter shutdown)
            pass

#: wall segments are this thick (their inner surface lies exactly on the track edge), metres
WALL_RADIUS = 0.5


@dataclass
class EnvConfig:
    """Settings of a drivesim env; every field is a keyword argument of ``gymnasium.make``.

    SI units: metres, seconds; angles in degrees where noted.
    """

    track: Any = "oval"
    """Built-in track name, path to a ``.toml`` track file, a :class:`drivesim.tracks.Track`,
    or ``"random:SEED"``. Ignored by ``RandomTrack-v0`` (which draws one at every reset)."""
    obstacles: Any = None
    """Extra box obstacles, a list of tables in the track-file format (``x, y`` or ``s, offset``;
    ``length, width, angle``)."""
    start: Any = None
    """Start pose override: ``(x, y, heading_degrees)`` or ``{"x":, "y":, "heading":}``."""
    friction: Any = 1.0
    """Tyre grip multiplier (1.0 = dry asphalt, ~0.7 wet, ~0.2 ice), or ``(low, high)``: a new
    value drawn uniformly from ``self.np_random`` at every reset (domain randomisation); the
    value in use is ``info["friction"]``."""
    sensor_noise: float = 0.0
    """Standard deviation of the Gaussian noise added to each ray distance, metres."""
    sensor_dropout: float = 0.0
    """Probability that a ray reads maximum range at a step."""
    num_rays: int = 16
    """Number of range rays."""
    fov: float = 240.0
    """Field of view of the rays, degrees, centred on the heading (360 = all round)."""
    ray_range: float = 50.0
    """Ray length, metres (the normalising constant of the ray readings)."""
    max_steps: int = 2000
    """Truncation after this many policy steps."""
    physics_hz: float = 60.0
    """Physics rate (sub-steps per second); a whole multiple of ``policy_hz``."""
    policy_hz: float = 20.0
    """Policy (action) rate, steps per second; also the render frame rate."""
    terminate_on_collision: bool = True
    """End the episode when the car touches a wall or obstacle."""
    collision_penalty: float = 10.0
    """Reward subtracted for each new contact with a wall or obstacle."""
    contact_penalty: float = 0.0
    """Reward subtracted at every step that ends with the car touching a wall or obstacle (with
    ``terminate_on_collision=False``: makes riding along a wall cost more than one contact)."""
    progress_reward: float = 100.0
    """Reward for driving one full track length forward (scaled per metre of progress)."""
    time_penalty: float = 0.0
    """Reward subtracted at every step."""
    action_delay: int = 0
    """Actuator delay in policy steps: each action takes effect this many steps later (zeros
    before the first ones arrive)."""
    start_noise: float = 1.0
    """Scale of the random start perturbation drawn at reset: up to +-0.5 m sideways and +-3
    degrees of heading at 1.0; 0 starts exactly at the start pose."""
    render_mode: str | None = None
    """``None`` or ``"rgb_array"``."""
    render_size: Any = 400
    """Frame size in pixels: an int (square) or ``(width, height)``; even numbers suit video."""
    render_view: str = "track"
    """``"track"`` (the whole track) or ``"chase"`` (follows the car, heading up)."""
    track_seed_range: Any = (0, 1_000_000)
    """``RandomTrack-v0`` only: generator seeds are drawn from ``[low, high)``."""

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]) -> "EnvConfig":
        names = [f.name for f in fields(cls)]
        for key in kwargs:
            if key not in names:
                raise TypeError(f"drivesim: unknown keyword argument {key!r} (valid: {', '.join(names)})")
        cfg = cls(**kwargs)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        def bad(key: str, why: str) -> ValueError:
            return ValueError(f"drivesim: {key}={getattr(self, key)!r}: {why}")

        def number(key: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> None:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise bad(key, "must be a finite number")
            if lo is not None and (v < lo or (lo_open and v == lo)):
                raise bad(key, f"must be {'>' if lo_open else '>='} {lo:g}")
            if hi is not None and v > hi:
                raise bad(key, f"must be <= {hi:g}")
            setattr(self, key, float(v))

        def integer(key: str, lo: int) -> None:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise bad(key, "must be an integer")
            if v < lo:
                raise bad(key, f"must be >= {lo}")
            setattr(self, key, int(v))

        fr = self.friction
        if isinstance(fr, (tuple, list)):
            ok = (len(fr) == 2 and all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                                       and math.isfinite(v) for v in fr) and 0 < fr[0] <= fr[1])
            if not ok:
                raise bad("friction", "must be a number > 0 or (low, high) with 0 < low <= high")
            self.friction = (float(fr[0]), float(fr[1]))
        else:
            number("friction", 0.0, lo_open=True)
        number("sensor_noise", 0.0)
        number("sensor_dropout", 0.0, 1.0)
        integer("num_rays", 1)
        number("fov", 0.0, 360.0, lo_open=True)
        number("ray_range", 0.0, lo_open=True)
        integer("max_steps", 1)
        integer("action_delay", 0)
        number("physics_hz", 0.0, lo_open=True)
        number("policy_hz", 0.0, lo_open=True)
        ratio = self.physics_hz / self.policy_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise bad("physics_hz", f"must be a whole multiple of policy_hz={self.policy_hz:g}")
        if not isinstance(self.terminate_on_collision, (bool, np.bool_)):
            raise bad("terminate_on_collision", "must be True or False")
        number("collision_penalty")
        number("contact_penalty")
        number("progress_reward")
        number("time_penalty")
        number("start_noise", 0.0)
        if self.render_mode not in (None, "rgb_array"):
            raise bad("render_mode", "must be None or 'rgb_array'")
        rs = self.render_size
        if isinstance(rs, (int, np.integer)) and not isinstance(rs, bool):
            rs = (int(rs), int(rs))
        if (not isinstance(rs, (tuple, list)) or len(rs) != 2
                or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 16 <= v <= 4096 for v in rs)):
            raise bad("render_size", "must be an int or (width, height), each 16..4096 pixels")
        self.render_size = (int(rs[0]), int(rs[1]))
        if self.render_view not in ("track", "chase"):
            raise bad("render_view", "must be 'track' or 'chase'")
        tsr = self.track_seed_range
        if (not isinstance(tsr, (tuple, list)) or len(tsr) != 2 or not all(isinstance(v, (int, np.integer)) for v in tsr)
                or not 0 <= tsr[0] < tsr[1]):
            raise bad("track_seed_range", "must be (low, high) integers with 0 <= low < high")
        self.track_seed_range = (int(tsr[0]), int(tsr[1]))
        if not (self.track is None or isinstance(self.track, (str, os.PathLike, Track))):
            raise bad("track", "must be a built-in name, a path to a .toml file, a Track, or 'random:SEED'")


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

    | keyword                  | default  | meaning                                                        |
    |--------------------------|----------|----------------------------------------------------------------|
    | `track`                  | "oval"   | built-in name, `.toml` path, `Track`, or "random:SEED"         |
    | `obstacles`              | None     | extra boxes (track-file format: x, y or s, offset; length, width, angle) |
    | `start`                  | None     | start pose `(x, y, heading_deg)` or `{x, y, heading}`          |
    | `friction`               | 1.0      | tyre grip multiplier, or (low, high) drawn at each reset       |
    | `sensor_noise`           | 0.0      | ray noise std, metres                                          |
    | `sensor_dropout`         | 0.0      | probability a ray reads max range                              |
    | `num_rays`, `fov`, `ray_range` | 16, 240.0, 50.0 | rays, field of view (degrees), range (metres)       |
    | `max_steps`              | 2000     | truncation                                                     |
    | `physics_hz`, `policy_hz`| 60, 20   | physics and action rates (a whole multiple); render_fps = policy_hz |
    | `terminate_on_collision` | True     | end the episode at a contact                                   |
    | `collision_penalty`      | 10.0     | per new contact                                                |
    | `contact_penalty`        | 0.0      | per step spent touching a wall or obstacle                     |
    | `progress_reward`        | 100.0    | for one lap of progress                                        |
    | `time_penalty`           | 0.0      | per step                                                       |
    | `action_delay`           | 0        | actuator delay, policy steps                                   |
    | `start_noise`            | 1.0      | scale of the random start perturbation                         |
    | `render_mode`            | None     | None or "rgb_array"                                            |
    | `render_size`            | 400      | pixels: int or (width, height)                                 |
    | `render_view`            | "track"  | "track" (whole track) or "chase" (follows the car)             |

    :class:`EnvConfig` documents each. Unknown keywords raise ``TypeError``, bad values
    ``ValueError`` naming the key, bad tracks :class:`drivesim.TrackError`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    _random_track = False

    def __init__(self, **kwargs: Any):
        self.config = cfg = EnvConfig.from_kwargs(kwargs)
        self.metadata = {**type(self).metadata, "render_fps": cfg.policy_hz}
        self.render_mode = cfg.render_mode
        self.car_params = CarParams()
        self.substeps = int(round(cfg.physics_hz / cfg.policy_hz))
        self.dt = 1.0 / cfg.physics_hz
        self.step_dt = self.substeps * self.dt
        n = cfg.num_rays
        self._obs_dim = n + 3
        low = np.concatenate([np.zeros(n), -np.ones(3)]).astype(np.float32)
        high = np.ones(n + 3, dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._renderer = None
        self.track: Track | None = None
        self.space: pymunk.Space | None = None
        self._needs_reset = True
        self._trail: list[tuple[float, float]] = []
        if not self._random_track:
            self._build_world(load_track(cfg.track if cfg.track is not None else "oval"))

    # -- world -------------------------------------------------------------------------
    def _build_world(self, track: Track) -> None:
        cfg = self.config
        extra = parse_obstacles(cfg.obstacles, track, "obstacles (env keyword)") if cfg.obstacles else []
        if extra:
            track = track.with_obstacles(extra)
        if cfg.start is not None:
            track = dataclasses.replace(track)
            track.start = parse_start("start (env keyword)", cfg.start)
        if cfg.start is not None or extra:
            check_start("start (env keyword)" if cfg.start is not None else "obstacles (env keyword)", track)
        self.track = track
        self.obstacles = list(track.obstacles)
        space = pymunk.Space()
        space.iterations = 10
        static = space.static_body
        left, right = track.edges(track.half_width + WALL_RADIUS)
        left, right = simplify_closed(left, 0.02), simplify_closed(right, 0.02)
        wall_filter = pymunk.ShapeFilter(categories=CAT_WALL)
        ob_filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE)
        segments = []  # (a, b, radius, filter)
        for edge in (left, right):
            nxt = np.roll(edge, -1, axis=0)
            for a, b in zip(edge.tolist(), nxt.tolist()):
                segments.append((tuple(a), tuple(b)))
        polys = [[tuple(p) for p in ob.corners().tolist()] for ob in self.obstacles]
        shapes = []
        for a, b in segments:
            shapes.append(pymunk.Segment(static, a, b, WALL_RADIUS))
        for corners in polys:
            shapes.append(pymunk.Poly(static, corners))
        n_seg = len(segments)
        if _RAW:  # the same settings as the properties below, without their Python overhead
            cw = _ffi.new("cpShapeFilter *", (0, CAT_WALL, 0xFFFFFFFF))[0]
            co = _ffi.new("cpShapeFilter *", (0, CAT_OBSTACLE, 0xFFFFFFFF))[0]
            for k, sh in enumerate(shapes):
                cs = sh._shape
                _lib.cpShapeSetFriction(cs, 0.5)
                _lib.cpShapeSetElasticity(cs, 0.2)
                _lib.cpShapeSetCollisionType(cs, COLL_STATIC)
                _lib.cpShapeSetFilter(cs, cw if k < n_seg else co)
        else:  # pragma: no cover
            for k, sh in enumerate(shapes):
                sh.friction = 0.5
                sh.elasticity = 0.2
                sh.collision_type = COLL_STATIC
                sh.filter = wall_filter if k < n_seg else ob_filter
        space.add(*shapes)
        # rays are cast in a query-only copy of the static world, indexed by a spatial hash
        # (see drivesim.sensors); the physics space keeps its bounding-box tree (cheap steps)
        self.ray_space = ray_space = _QuerySpace(segments, WALL_RADIUS, polys, 4.0, max(1000, 4 * len(shapes)))
        space.on_collision(COLL_CAR, COLL_STATIC, begin=self._on_begin, separate=self._on_separate)
        self._touching = 0
        self.space = space
        fr = cfg.friction
        self.car = Car(space, self.car_params, friction=fr if not isinstance(fr, tuple) else fr[1], group=1)
        self.sensor = RaySensor(ray_space.space, cfg.num_rays, cfg.fov, cfg.ray_range, group=1, nearest_space=space)
        # centreline as plain lists for the per-step projection
        self._cx = track.centerline[:, 0].tolist()
        self._cy = track.centerline[:, 1].tolist()
        self._tx = track.tangents[:, 0].tolist()
        self._ty = track.tangents[:, 1].tolist()
        self._sl = track.seg_len.tolist()
        self._s0 = track.cum_s[:-1].tolist()
        self._hd = track.headings.tolist()
        self._nseg = len(self._cx)
        self._bounds = track.bounds(margin=10.0)
        self._corridor = track.half_width + 2.0
        self._lost = track.half_width + 1.0
        self._clear_max = min(self.config.ray_range, track.width + 5.0)  # clearance is reported up to this
        self._reward_per_m = self.config.progress_reward / track.length
        if self._renderer is not None:
            self._renderer.set_track(track)

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        # a collision is the car going from touching nothing to touching something
        if self._touching == 0:
            self._contacts += 1
        self._touching += 1

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self._touching > 0:
            self._touching -= 1

    # -- gym API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._random_track:
            lo, hi = self.config.track_seed_range
            self.track_seed = int(self.np_random.integers(lo, hi))
            self._build_world(generate_track(self.track_seed))
        track = self.track
        x, y, h = track.start_pose
        k = self.config.start_noise
        if k > 0:
            i0, _, _ = track.project(x, y)
            nx, ny = track.normals[i0]
            off = float(self.np_random.uniform(-0.5, 0.5)) * k
            x, y = x + off * nx, y + off * ny
            h += math.radians(float(self.np_random.uniform(-3.0, 3.0)) * k)
        fr = self.config.friction
        if isinstance(fr, tuple):
            self.car.set_friction(float(self.np_random.uniform(fr[0], fr[1])))
        self.car.reset(x, y, h)
        self._contacts = 0
        self._touching = 0
        seg, s, _ = track.project(x, y)
        self._seg = seg
        self._s = s
        self._hd_now = self._hd[seg]
        self._progress = 0.0
        self._laps = 0
        self._lap_times: list[float] = []
        self._lap_start = 0.0
        self._time = 0.0
        self._steps = 0
        self._collisions = 0
        self._needs_reset = False
        self._trail = [(x, y)]
        d = self.config.action_delay
        self._delayed = collections.deque([(0.0, 0.0)] * d) if d > 0 else None
        self._last_rays = None
        obs, clearance = self._observe(x, y, h, 0.0, None)
        return obs, self._info(0.0, clearance)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("drivesim: call reset() before step() (the episode has ended or not begun)")
        try:
            steer = float(action[0])
            throttle = float(action[1])
            n = len(action)
        except (TypeError, IndexError, ValueError):
            raise ValueError(f"drivesim: action must be [steering, throttle], got {action!r}") from None
        if n != 2:
            raise ValueError(f"drivesim: action must have 2 elements [steering, throttle], got {n}: {action!r}")
        if not (math.isfinite(steer) and math.isfinite(throttle)):
            raise ValueError(f"drivesim: action must be finite, got {action!r}")
        steer = -1.0 if steer < -1.0 else (1.0 if steer > 1.0 else steer)
        throttle = -1.0 if throttle < -1.0 else (1.0 if throttle > 1.0 else throttle)
        if self._delayed is not None:
            self._delayed.append((steer, throttle))
            steer, throttle = self._delayed.popleft()
        car = self.car
        car.steer_cmd = steer
        car.throttle = throttle
        self._contacts = 0
        dt = self.dt
        for _ in range(self.substeps):
            car.substep(dt)
        self._steps += 1
        self._time = self._steps * self.step_dt
        x, y, ang, speed = car.read_state()
        cfg = self.config

        out = not (math.isfinite(x) and math.isfinite(y) and math.isfinite(ang))
        lat = 0.0
        if not out:
            lat = self._project(x, y)
            b = self._bounds
            out = lat > self._corridor or x < b[0] or y < b[1] or x > b[2] or y > b[3]
        delta = 0.0
        if not out:
            s_new = self._s_now
            L = self.track.length
            delta = s_new - self._s
            if delta > L / 2:
                delta -= L
            elif delta < -L / 2:
                delta += L
            self._s = s_new
            self._progress += delta
            if self._progress >= (self._laps + 1) * L:
                self._laps += 1
                self._lap_times.append(round(self._time - self._lap_start, 6))
                self._lap_start = self._time
        hits = self._contacts
        if out:
            hits = max(hits, 1)
            self._place_safely()
            x, y, ang, speed = car.read_state()
        self._collisions += hits
        reward = self._reward_per_m * delta - cfg.collision_penalty * hits - cfg.time_penalty
        if self._touching and cfg.contact_penalty:
            reward -= cfg.contact_penalty
        terminated = bool(out or (hits > 0 and cfg.terminate_on_collision))
        truncated = (not terminated) and self._steps >= cfg.max_steps
        if terminated or truncated:
            self._needs_reset = True
        if self.render_mode is not None:
            trail = self._trail
            trail.append((x, y))
            if len(trail) > 4000:
                del trail[:2000]
        obs, clearance = self._observe(x, y, ang, speed, 0.0 if hits else None)
        return obs, reward, terminated, truncated, self._info(speed, clearance)

    def _place_safely(self) -> None:
        """After a non-finite state or an escape from the track: put the car back on the
        centreline at its last known position, stopped (the episode then terminates)."""
        x, y, h = self.track.point_at(self._s)
        body = self.car.body
        body.position = (x, y)
        body.angle = h
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(body)

    def _project(self, x: float, y: float) -> float:
        """Project onto the centreline by walking from the last segment; sets ``_seg``,
        ``_s_now`` and ``_hd_now``; returns the distance to the centreline."""
        cx, cy, tx, ty, sl = self._cx, self._cy, self._tx, self._ty, self._sl
        n = self._nseg
        i = self._seg
        dx = x - cx[i]
        dy = y - cy[i]
        t = dx * tx[i] + dy * ty[i]
        for _ in range(64):
            if t > sl[i]:  # beyond the end: try the next segment
                j = i + 1 if i + 1 < n else 0
                dxj = x - cx[j]
                dyj = y - cy[j]
                tj = dxj * tx[j] + dyj * ty[j]
                if tj < 0.0:  # outside a corner: the vertex j is nearest
                    i, t, dx, dy = j, 0.0, dxj, dyj
                    break
                i, t, dx, dy = j, tj, dxj, dyj
            elif t < 0.0:  # before the start: try the previous segment
                j = i - 1 if i > 0 else n - 1
                dxj = x - cx[j]
                dyj = y - cy[j]
                tj = dxj * tx[j] + dyj * ty[j]
                if tj > sl[j]:
                    t = 0.0
                    break
                i, t, dx, dy = j, tj, dxj, dyj
            else:
                break
        ex = dx - t * tx[i]
        ey = dy - t * ty[i]
        dist = math.sqrt(ex * ex + ey * ey)
        if dist > self._lost:  # lost (e.g. teleported): full search
            i, s_full, lat = self.track.project(x, y)
            t = s_full - self._s0[i]
            dist = abs(lat)
        self._seg = i
        self._s_now = self._s0[i] + t
        self._hd_now = self._hd[i]
        return dist

    def _observe(self, x: float, y: float, ang: float, speed: float, clearance: float | None):
        cfg = self.config
        rays = self.sensor.cast_fractions(x, y, ang)
        r = cfg.ray_range
        if cfg.sensor_noise > 0.0 or cfg.sensor_dropout > 0.0:
            arr = np.asarray(rays)
            if cfg.sensor_noise > 0.0:
                arr = np.clip(arr + self.np_random.normal(0.0, cfg.sensor_noise / r, arr.shape), 0.0, 1.0)
            if cfg.sensor_dropout > 0.0:
                arr = np.where(self.np_random.random(arr.shape) < cfg.sensor_dropout, 1.0, arr)
            rays = arr.tolist()
        self._last_rays = rays  # fractions of ray_range
        car = self.car
        p = car.p
        rel = (ang - self._hd_now + math.pi) % (2 * math.pi) - math.pi
        c = math.cos(ang)
        s = math.sin(ang)
        v = speed / p.max_speed
        v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
        st = car.steer / p.max_steer
        st = -1.0 if st < -1.0 else (1.0 if st > 1.0 else st)
        h = rel / math.pi
        h = -1.0 if h < -1.0 else (1.0 if h > 1.0 else h)
        rays.append(v)
        rays.append(st)
        rays.append(h)
        obs = np.array(rays, dtype=np.float32)
        del rays[-3:]
        if clearance is None:
            lim = self._clear_max
            d, px, py = self.sensor.nearest(x, y, lim)
            if d >= lim:
                clearance = lim
            else:
                ux, uy = px - x, py - y
                nrm = math.sqrt(ux * ux + uy * uy)
                if nrm > 1e-9:
                    ul = (ux * c + uy * s) / nrm
                    ut = (-ux * s + uy * c) / nrm
                    hsupport = (ul if ul > 0 else -ul) * p.length * 0.5 + (ut if ut > 0 else -ut) * p.width * 0.5
                else:
                    hsupport = 0.0
                clearance = d - hsupport if d > hsupport else 0.0
        return obs, clearance

    def _info(self, speed: float, clearance: float) -> dict[str, Any]:
        L = self.track.length
        lp = self._progress / L - self._laps
        return {
            "laps": self._laps,
            "lap_progress": 0.0 if lp < 0.0 else (1.0 if lp > 1.0 else lp),
            "lap_time": round(self._time - self._lap_start, 6),
            "lap_times": list(self._lap_times),
            "collisions": self._collisions,
            "speed": speed,
            "clearance": clearance,
            "progress": self._progress,
            "time": round(self._time, 6),
            "track": self.track.name,
            "friction": self.car.friction,
        }

    # -- rendering ---------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("drivesim: render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if not hasattr(self, "_laps"):
            raise gym.error.ResetNeeded("drivesim: call reset() before render()")
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self.config.render_size, self.config.render_view)
            self._renderer.set_track(self.track)
        return self._renderer.draw(self)

    def close(self):
        self._renderer = None

    # -- convenience -------------------------------------------------------------------
    @property
    def car_state(self) -> dict[str, float]:
        """``x, y, heading`` (rad), ``speed`` (m/s, signed), ``steer`` (rad) of the car."""
        car = self.car
        x, y = car.body.position
        return {"x": x, "y": y, "heading": car.body.angle, "speed": car.speed, "steer": car.steer}


class RandomTrackEnv(DriveEnv):
    """``drivesim/RandomTrack-v0``: :class:`DriveEnv` on a newly generated track at every
    reset, from a generator seed drawn from ``self.np_random`` in ``track_seed_range``
    (default ``[0, 1_000_000)``; held-out evaluation uses ``Track-v0`` with
    ``track="random:SEED"`` and SEED >= 1_000_000). The current seed is ``env.track_seed``.
    """

    _random_track = True

    def __init__(self, **kwargs: Any):
        if "track" in kwargs:
            raise TypeError("drivesim/RandomTrack-v0: 'track' is not accepted (a new track is generated at every "
                            "reset); use drivesim/Track-v0 with track='random:SEED' for a fixed one")
        super().__init__(**kwargs)
        self.track_seed = None
        lo, hi = self.config.track_seed_range
        self._build_world(generate_track(lo))  # a world to stand on before the first reset
