"""Several controllable cars on one track: ``drivesim.parallel_env(num_cars=N, **env_kwargs)``.

A PettingZoo :class:`~pettingzoo.ParallelEnv` (``pettingzoo``, the ``multi`` extra)::

    env = drivesim.parallel_env(num_cars=4, track="oval", traffic=4)
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: policy(obs[agent]) for agent in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

- Agents ``car_0`` .. ``car_{N-1}`` start on a grid behind the track's start pose (two
  columns, rows :data:`GRID_SPACING` m apart; ``car_0`` on the start pose itself when N = 1),
  each perturbed by ``start_noise``.
- Every agent has ``drivesim/Track-v0``'s observation and action spaces and its own reward
  (progress along the centreline, collision penalty), collision count and episode end: a car
  that touches a wall, an obstacle or another car (with ``terminate_on_collision``) or leaves
  the track is terminated; after ``max_steps`` steps it is truncated. A finished car leaves
  the track (its body is parked outside the world) and the agent leaves ``env.agents``.
- The cars are bodies of one :class:`drivesim.fleet.Fleet` (the traffic's cars layer, the ego
  car's tyre model): they push each other, and each car's rays see the others. ``traffic=``
  (as in ``Track-v0``) adds scripted traffic cars beside them; they react to the agents.
- ``info`` per agent: Track-v0's keys (laps, lap_progress, lap_time, lap_times, collisions,
  collisions_by, speed, clearance, progress, time, track, friction).

:class:`MultiCarVectorEnv` (``gymnasium.make_vec("drivesim/MultiCar-v0", num_envs=N,
vectorization_mode="vector_entry_point")``) is the same world as a Gymnasium vector env, one
sub-env a car, for training one shared policy on every car's experience: a finished car is
put back at once on the freest stretch of the track (same-step autoreset).

Not yet supported here (refused with an error naming the setting): ``render_mode``,
``randomize``, ``ray_hit_info``, ``observe_motion``, ``observe_grip``, ``observe_route``,
``observe_objects``, ``observe_width``, ``observe_pass_plan``.
"""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np
import pymunk
from gymnasium.utils import seeding

from .car import CAT_OBSTACLE, COLL_STATIC, COLL_TRAFFIC, CarParams
from .config import EnvConfig, EnvConfigError, extra_readings
from .env import _check_action as check_action, car_observation, drive_spaces, outline_clearance
from .fleet import Fleet
from .progress import Progress
from .sensors import RaySensor
from .traffic import PRESETS, TrafficCar, _box_at, car_boxes_overlap
from .world import CONTACT_KINDS, World, resolve_track, resolve_traffic

try:
    from pettingzoo import ParallelEnv
except ImportError as err:  # pragma: no cover
    raise ImportError("drivesim.parallel_env needs PettingZoo: pip install 'drivesim[multi]'") from err

__all__ = ["parallel_env", "MultiCarEnv", "GRID_SPACING", "MAX_CARS"]

#: metres between the rows of the start grid
GRID_SPACING = 8.0
#: the most controllable cars on one track
MAX_CARS = 32
#: a finished car is parked this far outside the world's bounds (nothing reaches it there)
_PARK = 1.0e4


def parallel_env(num_cars: int = 2, **env_kwargs: Any) -> "MultiCarEnv":
    """``num_cars`` controllable cars on one track; ``env_kwargs`` are ``drivesim/Track-v0``'s."""
    return MultiCarEnv(num_cars=num_cars, **env_kwargs)


class MultiCarEnv(ParallelEnv):
    """``num_cars`` controlled cars (agents ``car_0`` ..) on one ``Track-v0`` track; see the module."""

    metadata = {"name": "drivesim_multicar_v0", "render_modes": [], "render_fps": 20, "is_parallelizable": True}

    def __init__(self, num_cars: int = 2, **env_kwargs: Any):
        if isinstance(num_cars, bool) or not isinstance(num_cars, (int, np.integer)) or not 1 <= num_cars <= MAX_CARS:
            raise EnvConfigError("num_cars", num_cars, f"must be an integer from 1 to {MAX_CARS}")
        self.config = cfg = EnvConfig.from_kwargs(env_kwargs, env_id="drivesim.parallel_env")
        unsupported = {**({"render_mode": cfg.render_mode} if cfg.render_mode else {}), **extra_readings(cfg)}
        if unsupported:
            key, value = next(iter(unsupported.items()))
            raise EnvConfigError(key, value, "not supported by drivesim.parallel_env yet")
        if cfg.randomize.active:
            raise EnvConfigError("randomize", env_kwargs.get("randomize"), "not supported by drivesim.parallel_env yet")
        self.num_cars = n = int(num_cars)
        self.possible_agents = [f"car_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space, act_space = drive_spaces(cfg)
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, act_space)
        self.metadata = {**type(self).metadata, "render_fps": cfg.policy_hz}
        self.substeps = int(round(cfg.physics_hz / cfg.policy_hz))
        self.dt = 1.0 / cfg.physics_hz
        self.step_dt = self.substeps * self.dt
        self.car_params = p = CarParams()
        self.world = world = World(resolve_track(cfg))
        self.track = track = world.track
        self.grid = start_grid(track, n, p)
        traffic = resolve_traffic(cfg, track, track.start_pose, p)
        _check_traffic_clear_of_grid(cfg, traffic, track, self.grid, p)
        # the agents' cars in the fleet: controlled from outside (their behaviour is never used)
        mine = [TrafficCar(s, off, 0.0, PRESETS["stopped"], "controlled") for s, off in _grid_lanes(track, self.grid)]
        fr = cfg.friction
        self.fleet = Fleet(world.space, track, mine + traffic, p, fr if not isinstance(fr, tuple) else fr[1],
                           controlled=[True] * n + [False] * len(traffic))
        self.sensors = [RaySensor(world.ray_space.space, cfg.num_rays, cfg.fov, cfg.ray_range,
                                  nearest_space=world.space, layout=cfg.ray_layout) for _ in range(n)]
        self.progress = [Progress(track) for _ in range(n)]
        self._clear_max = min(cfg.ray_range, track.width + 5.0)
        self._reward_per_m = cfg.progress_reward / track.length
        world.space.on_collision(COLL_TRAFFIC, COLL_STATIC, begin=self._begin, separate=self._separate)
        world.space.on_collision(COLL_TRAFFIC, COLL_TRAFFIC, begin=self._begin, separate=self._separate)
        self._car_of: dict[pymunk.Shape, int] = {}
        self.np_random, _ = seeding.np_random()
        self._hit = np.full(cfg.num_rays, -1, dtype=np.int64)
        self._obstacle_s = [track.project(ob.x, ob.y)[1] for ob in track.obstacles]
        self.time = 0.0

    # -- PettingZoo API -------------------------------------------------------------------
    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        cfg = self.config
        fleet = self.fleet
        fr = cfg.friction
        if isinstance(fr, tuple):
            fleet.set_friction(float(self.np_random.uniform(fr[0], fr[1])))
        fleet.reset()
        self._car_of = {shape: i for i, shape in enumerate(fleet.shapes[: self.num_cars])}
        n = self.num_cars
        self.world_steps = 0
        self.time = 0.0
        self.steps = np.zeros(n, dtype=np.int64)
        self.collisions = np.zeros(n, dtype=np.int64)
        self.collisions_by = [dict.fromkeys(CONTACT_KINDS, 0) for _ in range(n)]
        self._touching = np.zeros(n, dtype=np.int64)
        self._new = [dict.fromkeys(CONTACT_KINDS, 0) for _ in range(n)]
        self._parked = np.zeros(fleet.n, dtype=np.bool_)
        self._delayed = [collections.deque() for _ in range(n)]
        self._spawn_time = np.zeros(n)  # simulated s at which each car's episode began
        for i in range(n):
            self._start(i, *self._noisy(*self.grid[i]))
        fleet.sync()
        fleet.decide(self.step_dt)
        self.agents = list(self.possible_agents)
        obs, infos = {}, {}
        for a in self.agents:
            obs[a], infos[a] = self._observe(self._index[a], None)
        return obs, infos

    def step(self, actions: dict[str, Any]):
        fleet = self.fleet
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(f"drivesim.parallel_env: actions are needed for exactly the live agents {self.agents}; "
                             + (f"missing {missing}" if missing else f"not live: {extra}"))
        for a, action in actions.items():
            i = self._index[a]
            steer, throttle = check_action(action)
            if self.config.action_delay:
                self._delayed[i].append((steer, throttle))
                steer, throttle = self._delayed[i].popleft()
            fleet.set_controls(i, steer, throttle)
        for new in self._new:
            for kind in new:
                new[kind] = 0
        space, dt = self.world.space, self.dt
        for _ in range(self.substeps):
            fleet.substep(dt)
            space.step(dt)
        fleet.sync()
        self.world_steps += 1
        self.time = self.world_steps * self.step_dt
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for a in self.agents:
            i = self._index[a]
            rewards[a], terms[a], truncs[a], hit = self._advance(i)
            obs[a], infos[a] = self._observe(i, 0.0 if hit else None)
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        for a in terms:
            if terms[a] or truncs[a]:
                self._park(self._index[a])
        fleet.decide(self.step_dt)
        return obs, rewards, terms, truncs, infos

    def close(self) -> None:
        pass

    def respawn(self, agent: str) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode for a finished ``agent`` while the others drive on: its car
        stands on the centreline of the freest stretch of the track (the farthest, along the
        track, from every other car and obstacle), perturbed like a start pose; the agent is
        live again. Returns its first observation and info (the vector env's autoreset)."""
        i = self._index[agent]
        if agent in self.agents:
            raise ValueError(f"drivesim.parallel_env: {agent} is still driving")
        L = self.track.length
        fleet = self.fleet
        taken = [fleet.s[j] for j in range(fleet.n) if j != i and not self._parked[j]] + self._obstacle_s
        candidates = np.arange(64) * (L / 64)
        if taken:
            gaps = np.abs(candidates[:, None] - np.array(taken)[None, :]) % L
            free = np.minimum(gaps, L - gaps).min(axis=1)
            s = float(candidates[int(np.argmax(free))])
        else:
            s = float(candidates[0])
        self._start(i, *self._noisy(*self.track.point_at(s)))
        fleet.sync()
        self.agents.append(agent)
        self.agents.sort(key=self._index.get)
        return self._observe(i, None)

    # -- one car -------------------------------------------------------------------------
    def _noisy(self, x: float, y: float, h: float) -> tuple[float, float, float]:
        """A start pose perturbed like Track-v0's (``start_noise``), from ``self.np_random``."""
        k = self.config.start_noise
        if k > 0:
            i0, _, _ = self.track.project(x, y)
            nx, ny = self.track.normals[i0]
            off = float(self.np_random.uniform(-0.5, 0.5)) * k
            x, y = x + off * nx, y + off * ny
            h += math.radians(float(self.np_random.uniform(-3.0, 3.0)) * k)
        return x, y, h

    def _start(self, i: int, x: float, y: float, h: float) -> None:
        """Car ``i`` standing at ``(x, y, h)``, controls zero, its episode counters cleared."""
        self._move(i, x, y, h)
        self._parked[i] = False
        self.steps[i] = 0
        self.collisions[i] = 0
        self.collisions_by[i] = dict.fromkeys(CONTACT_KINDS, 0)
        self._touching[i] = 0
        self._delayed[i] = collections.deque([(0.0, 0.0)] * self.config.action_delay)
        self.progress[i].reset(x, y)
        self._spawn_time[i] = self.time

    def _move(self, i: int, x: float, y: float, h: float) -> None:
        fleet = self.fleet
        body = fleet.bodies[i]
        body.position = (x, y)
        body.angle = h
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        self.world.space.reindex_shapes_for_body(body)
        fleet.steer[i] = fleet.steer_cmd[i] = fleet.throttle[i] = 0.0

    def _park(self, i: int) -> None:
        b = self.world.bounds
        self._move(i, b[2] + _PARK + GRID_SPACING * i, b[3] + _PARK, 0.0)
        self._parked[i] = True

    def _advance(self, i: int) -> tuple[float, bool, bool, int]:
        """Car ``i``'s reward, terminated, truncated and new contacts for the step just made."""
        cfg = self.config
        fleet = self.fleet
        self.steps[i] += 1
        x, y, ang = fleet.x[i], fleet.y[i], fleet.angle[i]
        progress = self.progress[i]
        b = self.world.bounds
        out = not (math.isfinite(x) and math.isfinite(y) and math.isfinite(ang))
        if not out:
            out = progress.project(x, y) > self.world.corridor or not (b[0] <= x <= b[2] and b[1] <= y <= b[3])
        delta = 0.0 if out else progress.advance(self.time - self._spawn_time[i])
        new = self._new[i]
        hits = sum(new.values())
        for kind, k in new.items():
            self.collisions_by[i][kind] += k
        if out:
            if not hits:
                self.collisions_by[i]["off_track"] += 1
            hits = max(hits, 1)
        self.collisions[i] += hits
        reward = self._reward_per_m * delta - cfg.collision_penalty * hits - cfg.time_penalty
        if self._touching[i] and cfg.contact_penalty:
            reward -= cfg.contact_penalty
        terminated = bool(out or (hits > 0 and cfg.terminate_on_collision))
        truncated = (not terminated) and int(self.steps[i]) >= cfg.max_steps
        return float(reward), terminated, truncated, hits

    def _observe(self, i: int, clearance: float | None) -> tuple[np.ndarray, dict[str, Any]]:
        cfg = self.config
        fleet = self.fleet
        x, y, ang, speed = float(fleet.x[i]), float(fleet.y[i]), float(fleet.angle[i]), float(fleet.speed[i])
        sensor = self.sensors[i]
        frac = np.array(sensor.cast_fractions(x, y, ang))
        unseen = self._parked.copy()  # parked cars, and the car itself, are not seen
        unseen[i] = True
        fleet.cast_rays(x, y, ang, sensor.dirs, sensor.ray_range, frac, self._hit, unseen)
        if cfg.sensor_noise > 0.0:
            frac = np.clip(frac + self.np_random.normal(0.0, cfg.sensor_noise / cfg.ray_range, frac.shape), 0.0, 1.0)
        if cfg.sensor_dropout > 0.0:
            frac = np.where(self.np_random.random(frac.shape) < cfg.sensor_dropout, 1.0, frac)
        progress = self.progress[i]
        obs = car_observation(frac.tolist(), speed, float(fleet.steer[i]), ang - progress.track_heading, self.car_params)
        if clearance is None:
            clearance = outline_clearance(sensor, self.car_params, x, y, ang, self._clear_max)
        t = round(float(self.time - self._spawn_time[i]), 6)
        info = {
            "laps": progress.laps, "lap_progress": progress.lap_progress(),
            "lap_time": round(t - progress.lap_start, 6), "lap_times": list(progress.lap_times),
            "collisions": int(self.collisions[i]), "collisions_by": dict(self.collisions_by[i]),
            "speed": speed, "clearance": clearance, "progress": progress.distance, "time": t,
            "track": self.track.name, "friction": fleet.friction,
        }
        return obs, info

    # -- contacts ------------------------------------------------------------------------
    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        a, b = arbiter.shapes
        for me, other in ((a, b), (b, a)):
            i = self._car_of.get(me)
            if i is None:
                continue
            if self._touching[i] == 0:
                kind = "car" if other.collision_type == COLL_TRAFFIC else (
                    "obstacle" if other.filter.categories & CAT_OBSTACLE else "wall")
                self._new[i][kind] += 1
            self._touching[i] += 1

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        for me in arbiter.shapes:
            i = self._car_of.get(me)
            if i is not None and self._touching[i] > 0:
                self._touching[i] -= 1


def start_grid(track, n: int, params: CarParams) -> list[tuple[float, float, float]]:
    """``n`` start poses: two columns either side of the centreline, rows :data:`GRID_SPACING`
    m apart going back from the track's start pose (one car: the start pose itself).
    Raises :class:`EnvConfigError` (key ``num_cars``) when they do not fit on the track."""
    x0, y0, _ = track.start_pose
    _, s0, lat0 = track.project(x0, y0)
    if n == 1:
        return [track.start_pose]
    side = min(2.0, track.half_width - params.width / 2 - 0.6)
    if side < params.width / 2 + 0.3:
        raise EnvConfigError("num_cars", n, f"the {track.width:g} m-wide track has no room for two cars side by side")
    if (n + 1) // 2 * GRID_SPACING > track.length / 2:
        raise EnvConfigError("num_cars", n, f"{n} cars do not fit on the start grid of a {track.length:.0f} m track")
    poses = []
    for i in range(n):
        x, y, h = track.point_at(s0 - (i // 2) * GRID_SPACING, side if i % 2 == 0 else -side)
        reach = math.hypot(params.length, params.width) / 2 + 0.5
        for k, ob in enumerate(track.obstacles):
            if math.hypot(ob.x - x, ob.y - y) < reach + math.hypot(ob.length, ob.width) / 2:
                raise EnvConfigError("num_cars", n, f"car_{i}'s grid slot overlaps the track's obstacles[{k}]")
        poses.append((x, y, h))
    return poses


def _grid_lanes(track, grid) -> list[tuple[float, float]]:
    """``(s, offset)`` of each grid pose."""
    return [tuple(track.project(x, y)[1:]) for x, y, _ in grid]


def _check_traffic_clear_of_grid(cfg: EnvConfig, traffic, track, grid, p: CarParams) -> None:
    """Traffic may not stand on the start grid (the traffic's own check knows one start pose)."""
    slots = [_box_at(track, s, off, p.length, p.width) for s, off in _grid_lanes(track, grid)]
    for j, car in enumerate(traffic):
        box = _box_at(track, car.s, car.offset, p.length, p.width)
        for i, slot in enumerate(slots):
            if car_boxes_overlap(box, slot, margin=0.5):
                raise EnvConfigError("traffic", cfg.traffic, f"traffic[{j}] stands on car_{i}'s start grid slot")
