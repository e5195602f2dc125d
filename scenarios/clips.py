"""Clips of runs for the HTML report: H.264 mp4s trimmed to the moment a run went wrong.

A clip shows the window ``[moment - CLIP_BEFORE, moment + CLIP_AFTER]`` of a run, made one of
two ways:

- *pose replay*: drivesim's own renderer draws the recorded poses, rays and trail of the
  window's steps onto the run's track (drivesim runs without moving actors); a highway-env
  run's recorded lanes, cars and ego are drawn top-down with OpenCV. Nothing is simulated
  again, so a clip costs its few seconds of frames;
- *re-run* (drivesim with traffic, or when the pose replay cannot be used): the
  run is driven again (same scenario, seed and driver: the simulator is deterministic, so it
  replays exactly) with ``render_mode="rgb_array"``, keeping the window's frames and
  stopping once the window is past.

Frames go through :class:`drivesim.video.VideoWriter` (libx264, yuv420p, ``+faststart``).

The *failing moment* of a run (:func:`failing_moment`), in simulated seconds:

1. its first collision, if it had one;
2. else its smallest clearance, if a clearance criterion failed;
3. else its smallest time to collision, if a time-to-collision criterion failed;
4. else its end (a lap too slow, too little progress, a regression of the end result).
"""

from __future__ import annotations

import functools
import math
import os
from types import SimpleNamespace
from typing import Any

import numpy as np

CLIP_BEFORE = 3.0  # s of the run shown before the failing moment
CLIP_AFTER = 2.0  # s after it (then the last frame is held for a second)
CLIP_SIZE = 256  # px, drivesim's track view
CLIP_CRF = 30
CLIP_PRESET = "veryfast"  # libx264's: small files; "ultrafast" encodes faster into files ~4x larger
CLIP_FPS = 10.0  # frames per second at most: every other step at drivesim's 20 Hz (a clip is for looking, not timing)


def failing_moment(run, scenario) -> tuple[float, str]:
    """``(seconds into the run, why)`` of the moment a clip centres on."""
    traj = run.trajectory or {}
    t = np.asarray(traj.get("time", []), dtype=float)
    if len(t) == 0:
        return 0.0, "no trajectory"
    coll = np.nan_to_num(np.asarray(traj.get("collisions", []), dtype=float), nan=0.0)
    hit = np.flatnonzero(coll > coll[0]) if len(coll) else []
    if len(hit):
        return float(t[hit[0]]), "first collision"
    crit = scenario.criteria if scenario is not None else {}
    clear = np.asarray(traj.get("clearance", []), dtype=float)
    if "min_clearance" in crit and np.isfinite(clear).any() and any("min_clearance" in f for f in run.criteria_failures):
        return float(t[int(np.nanargmin(clear))]), "smallest clearance"
    return float(t[-1]), "end of the run"


def clip_window(run, scenario) -> dict[str, Any]:
    """The clip of ``run``: ``first_step``, ``last_step`` (inclusive; step 0 is the reset),
    ``start``, ``end``, ``moment`` (simulated s), ``why`` and ``fps`` (real time)."""
    moment, why = failing_moment(run, scenario)
    t = np.asarray((run.trajectory or {}).get("time", [0.0]), dtype=float)
    t = t if len(t) else np.zeros(1)
    first = int(np.searchsorted(t, moment - CLIP_BEFORE - 1e-9))
    last = max(first, int(np.searchsorted(t, moment + CLIP_AFTER + 1e-9, side="right")) - 1)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.05
    step_fps = 1.0 / dt if dt > 0 else 20.0
    stride = max(1, int(round(step_fps / CLIP_FPS)))
    steps = list(range(last, first - 1, -stride))[::-1]  # the window's last step is always drawn
    return {"first_step": first, "last_step": last, "start": float(t[first]), "end": float(t[last]),
            "moment": moment, "why": why, "steps": steps, "fps": round(step_fps / stride, 3)}


def _render_overrides(scenario) -> dict[str, Any]:
    if scenario.family == "drivesim":
        return {"render_mode": "rgb_array", "render_size": CLIP_SIZE}
    return {"render_mode": "rgb_array"}


class _ReplayView:
    """The public parts of a drivesim env that :class:`drivesim.render.Renderer` draws
    (``track``, ``car``, ``trail``, ``last_rays``, ``sensor``, ``config``, ``contacts``,
    ``progress``, ``time``), set from a recorded step instead of a simulation."""

    def __init__(self, env):
        base = env.unwrapped
        self.track = base.track
        self.sensor = base.sensor
        self.config = base.config
        self._params = base.car.p
        self.contacts = SimpleNamespace(touching=0)
        self.progress = SimpleNamespace(laps=0, lap_start=0.0, lap_times=[])

    def show(self, traj: dict, i: int) -> None:
        x, y, h = (float(traj[k][i]) for k in ("x", "y", "heading"))
        self.car = SimpleNamespace(body=SimpleNamespace(position=(x, y), angle=h), p=self._params,
                                   speed=float(traj["speed"][i]))
        lo = max(0, i - 600)
        self.trail = np.stack([traj["x"][lo:i + 1], traj["y"][lo:i + 1]], axis=1).astype(float).tolist()
        rays = traj.get("rays")
        self.last_rays = None if rays is None else rays[i].astype(float).tolist()
        coll = traj["collisions"]
        self.contacts.touching = int(i > 0 and coll[i] > coll[i - 1])
        self.time = float(traj["time"][i])
        # laps and lap times from the progress (the readout in the frame's corner)
        laps = np.maximum(np.asarray(traj["progress"][:i + 1], dtype=float), 0.0) // self.track.length
        ends = np.flatnonzero(np.diff(laps) > 0) + 1
        starts = np.concatenate([[0.0], np.asarray(traj["time"], dtype=float)[ends]])
        self.progress = SimpleNamespace(laps=int(laps[-1]), lap_start=float(starts[-1]), lap_times=np.diff(starts).tolist())


_WORLDS: dict = {}


def _replay_world(scenario, env_overrides):
    """The last scenario's env and renderer, kept for the next clip (a suite's seeds of one
    scenario come one after another; building a world costs more than drawing a clip)."""
    key = (scenario.name, repr(sorted((env_overrides or {}).items())))
    if key not in _WORLDS:
        from drivesim.render import Renderer

        from scenarios.registry import make

        for env, _ in _WORLDS.values():
            env.close()
        _WORLDS.clear()
        _WORLDS[key] = (make(scenario, **(env_overrides or {})), Renderer((CLIP_SIZE, CLIP_SIZE), "track"))
    return _WORLDS[key]


ROAD, LANE, EGO, OTHER = (72, 72, 76), (230, 230, 230), (30, 120, 230), (235, 150, 30)
HIGHWAY_SPAN = 80.0  # m across a highway-env clip's frame, centred on the ego


def _box(x, y, h, length, width) -> np.ndarray:
    c, s = math.cos(h), math.sin(h)
    u, n = np.array([c, s]) * length / 2, np.array([-s, c]) * width / 2
    return np.array([[x, y]]) + np.array([u + n, -u + n, -u - n, u - n])


def _lanes_frame(traj: dict, i: int) -> np.ndarray:
    """A top-down frame of a recorded highway-env step: lane edges, the other cars, the ego
    (red once it has crashed), centred on the ego, north up."""
    import cv2

    size = CLIP_SIZE
    scale = size / HIGHWAY_SPAN
    cx, cy = float(traj["x"][i]), float(traj["y"][i])

    def px(p):
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        return np.round(np.stack([(p[:, 0] - cx) * scale + size / 2, (p[:, 1] - cy) * scale + size / 2], 1)
                        * 16).astype(np.int32)  # highway-env's y points down the screen, as here

    frame = np.full((size, size, 3), ROAD, np.uint8)
    for line in (traj.get("world") or {}).get("lines", []):
        cv2.polylines(frame, [px(line)], False, LANE, 1, cv2.LINE_AA, 4)
    for row in traj["actors"][i]:
        if np.all(np.isfinite(row)):
            cv2.fillPoly(frame, [px(_box(row[0], row[1], row[2], row[5], row[6]))], OTHER, cv2.LINE_AA, 4)
    length, width = traj.get("car_size", (5.0, 2.0))
    hit = i > 0 and traj["collisions"][i] > traj["collisions"][0]
    ego = px(_box(cx, cy, float(traj["heading"][i]), length, width))
    cv2.fillPoly(frame, [ego], (230, 30, 30) if hit else EGO, cv2.LINE_AA, 4)
    cv2.putText(frame, f"{abs(float(traj['speed'][i])) * 3.6:4.0f} km/h  {float(traj['time'][i]):5.1f} s", (6, 16),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return frame


def replay_clip(scenario, seed: int, traj: dict, path: str | os.PathLike, steps: list[int], fps: float,
                env_overrides: dict | None = None) -> dict[str, Any]:
    """Draw ``steps`` of a recorded drivesim run with drivesim's renderer (no simulation).
    Raises ``ValueError`` for a run it cannot draw this way."""
    from drivesim.video import VideoWriter

    if traj.get("family") == "highway-env" and "actors" in traj:
        draw = functools.partial(_lanes_frame, traj)
    elif traj.get("family") == "drivesim" and not traj.get("moving_actors"):
        env, renderer = _replay_world(scenario, env_overrides)
        env.reset(seed=int(seed))  # the run's world (a random track depends on the seed)
        view = _ReplayView(env)

        def draw(i):
            view.show(traj, i)
            return renderer.draw(view)
    else:
        raise ValueError("pose replay draws drivesim runs without moving actors, and highway-env runs")
    frame = None
    with VideoWriter(path, fps, preset=CLIP_PRESET, crf=CLIP_CRF) as writer:
        for i in steps:
            frame = draw(i)
            writer.write(frame)
        for _ in range(int(math.ceil(fps)) if frame is not None else 0):
            writer.write(frame)
    return {"path": os.fspath(path), "frames": writer.frames, "fps": fps, "codec": writer.codec, "how": "pose replay"}


def record_clip(scenario, seed: int, driver, path: str | os.PathLike, steps: list[int], fps: float,
                env_overrides: dict | None = None) -> dict[str, Any]:
    """Run ``scenario`` on ``seed`` with ``driver`` again and write the frames of ``steps``
    to ``path`` at ``fps``. Returns ``path``, ``frames``, ``fps``, ``codec`` and ``how``."""
    from drivesim.video import VideoWriter

    from scenarios.runner import run_scenario

    writer = VideoWriter(path, fps, preset=CLIP_PRESET, crf=CLIP_CRF)
    state: dict[str, Any] = {"last": None}

    wanted = set(steps)
    last_step = max(steps)

    def on_step(env, step: int) -> bool:
        if step > last_step:
            return True
        if step in wanted:
            state["last"] = env.render()
            writer.write(state["last"])
        return False

    overrides = {**(env_overrides or {}), **_render_overrides(scenario)}
    try:
        result = run_scenario(scenario, seed, driver, overrides, on_step=on_step)
        if result.status == "error" or state["last"] is None:
            why = result.error.strip().splitlines()[-1] if result.error else "no frame in the window"
            raise RuntimeError(f"cannot replay {result.key} for its clip: {why}")
        for _ in range(int(math.ceil(fps))):  # hold the last frame a second: the run often ends right there
            writer.write(state["last"])
    finally:
        writer.close()
    return {"path": os.fspath(path), "frames": writer.frames, "fps": fps, "codec": writer.codec, "how": "re-run"}


def make_clip(run, scenario, driver, path: str | os.PathLike, env_overrides: dict | None = None) -> dict[str, Any]:
    """The clip of ``run`` (recorded with ``record=True``): a pose replay where it can be,
    else a re-run. Returns what :func:`record_clip` does plus the window (:func:`clip_window`)."""
    window = clip_window(run, scenario)
    args = (window["steps"], window["fps"])
    try:
        info = replay_clip(scenario, run.seed, run.trajectory, path, *args, env_overrides=env_overrides)
    except Exception as err:  # noqa: BLE001 - a run the replay cannot draw is driven again
        info = record_clip(scenario, run.seed, driver, path, *args, env_overrides=env_overrides)
        info["how"] = f"re-run ({type(err).__name__}: {err})"
    return {**window, **info}
