"""Simulator benchmark (issue 3): drivesim vs highway-env, and render + H.264 encode.

    python bench/bench_sim.py [--repeat 3] [--steps 20000] [--highway-steps 1500] [--frames 1200]

Measures, in the same run:

1. ``drivesim/Track-v0`` (16 rays, no rendering) env steps per wall second in one process,
   through ``gymnasium.make`` (its default wrappers included), random actions, resets
   included; and simulated seconds per wall second (a step is 1/policy_hz = 0.05 s);
2. highway-env ``racetrack-v0`` with ``LidarObservation`` and ``ContinuousAction`` the same way
   (a step is 1/policy_frequency = 0.2 s there), and the ratio of the two;
3. rendering + H.264 encoding of a 400x400 episode (reference driver), end to end: frames
   per wall second from reset to the closed mp4 file.

Each figure is the best of ``--repeat`` runs (the machine is shared; the median is printed too).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import warnings

import numpy as np


def bench_drivesim(steps: int, seed: int = 0, warmup: int = 0, stats: dict | None = None,
                   **env_kwargs) -> tuple[float, float]:
    """``(env steps, simulated seconds)`` per wall second on the oval (``env_kwargs`` added),
    resets included, after ``warmup`` unmeasured steps; ``stats`` (if given) gets ``resets``
    and ``reset_wall`` (seconds of the measured wall time spent in ``reset``)."""
    import gymnasium as gym

    import drivesim  # noqa: F401

    env = gym.make("drivesim/Track-v0", track="oval", **env_kwargs)
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-1, 1, (1024, 2)).astype(np.float32)
    acts[:, 0] *= 0.3  # mostly forward driving, with crashes and resets now and then
    acts[:, 1] = np.abs(acts[:, 1])
    env.reset(seed=seed)
    for i in range(warmup):
        _, _, term, trunc, _ = env.step(acts[i & 1023])
        if term or trunc:
            env.reset()
    env.reset(seed=seed)
    resets, reset_wall = 0, 0.0
    clock = time.perf_counter
    t = clock()
    for i in range(steps):
        _, _, term, trunc, _ = env.step(acts[i & 1023])
        if term or trunc:
            t0 = clock()
            env.reset()
            reset_wall += clock() - t0
            resets += 1
    wall = clock() - t
    step_s = 1.0 / env.unwrapped.config.policy_hz
    env.close()
    if stats is not None:
        stats.update(resets=resets, reset_wall=reset_wall)
    return steps / wall, steps * step_s / wall


def bench_highway(steps: int, seed: int = 0) -> tuple[float, float]:
    import gymnasium as gym
    import highway_env  # noqa: F401

    config = {"observation": {"type": "LidarObservation"}, "action": {"type": "ContinuousAction"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("racetrack-v0", config=config)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        t = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        wall = time.perf_counter() - t
    step_s = 1.0 / env.unwrapped.config["policy_frequency"]
    env.close()
    return steps / wall, steps * step_s / wall


def bench_render(frames: int, size: int = 400, view: str = "track") -> tuple[float, str]:
    import gymnasium as gym

    import drivesim
    from drivesim.video import record_episode

    env = gym.make("drivesim/Track-v0", track="hairpins", render_mode="rgb_array", render_size=size,
                   render_view=view, max_steps=frames - 1)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "bench.mp4")
        t = time.perf_counter()
        result = record_episode(env, drivesim.ReferenceDriver(env), path, seed=0, progress=False)
        wall = time.perf_counter() - t
    env.close()
    return result["frames"] / wall, result["codec"]


def bench_random_reset(n: int = 40) -> float:
    """Milliseconds per ``RandomTrack-v0`` reset (a new track generated, validated and built)."""
    import gymnasium as gym

    import drivesim  # noqa: F401

    env = gym.make("drivesim/RandomTrack-v0")
    env.reset(seed=12345)
    t = time.perf_counter()
    for _ in range(n):
        env.reset()
    return (time.perf_counter() - t) / n * 1e3


def reference_laps() -> list[tuple[str, float, float, int]]:
    """``(track, length m, lap time s, collisions)`` of the reference driver's first lap
    (episode seed 0) on every shipped track."""
    import gymnasium as gym

    import drivesim

    out = []
    for name in drivesim.list_tracks():
        env = gym.make("drivesim/Track-v0", track=name, max_steps=10_000)
        driver = drivesim.ReferenceDriver(env)
        obs, info = env.reset(seed=0)
        while True:
            obs, _, term, trunc, info = env.step(driver(obs))
            if info["laps"] >= 1 or term or trunc:
                break
        lap = info["lap_times"][0] if info["lap_times"] else float("nan")
        out.append((name, env.unwrapped.track.length, lap, info["collisions"]))
        env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20000, help="drivesim steps per run")
    ap.add_argument("--highway-steps", type=int, default=1500, help="highway-env steps per run")
    ap.add_argument("--frames", type=int, default=1200, help="frames per render run")
    args = ap.parse_args(argv)

    ds, hw, rd, rc = [], [], [], []
    for _ in range(args.repeat):
        ds.append(bench_drivesim(args.steps))
        hw.append(bench_highway(args.highway_steps))
        rd.append(bench_render(args.frames))
        rc.append(bench_render(args.frames, view="chase"))
    best = lambda xs: max(xs, key=lambda r: r[0])  # noqa: E731
    med = lambda xs: statistics.median(r[0] for r in xs)  # noqa: E731
    (d_sps, d_sim), (h_sps, h_sim) = best(ds), best(hw)
    (r_fps, codec), (c_fps, _) = best(rd), best(rc)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores, load average {load:.2f}, best of {args.repeat}")
    print("| measure | drivesim Track-v0 | highway-env racetrack-v0 | ratio |")
    print("|---|---|---|---|")
    print(f"| env steps / s (best; median) | {d_sps:,.0f}; {med(ds):,.0f} | {h_sps:,.0f}; {med(hw):,.0f} | {d_sps / h_sps:.1f}x |")
    print(f"| simulated s / wall s | {d_sim:,.0f} | {h_sim:,.0f} | {d_sim / h_sim:.1f}x |")
    print(f"| render + {codec} encode, 400x400, frames / s (best; median) | track view {r_fps:,.0f}; {med(rd):,.0f} "
          f"/ chase view {c_fps:,.0f}; {med(rc):,.0f} | | |")
    print(f"| RandomTrack-v0 reset (new track generated, validated, built), ms | {bench_random_reset():.1f} | | |")
    print()
    print("| reference driver, first lap (seed 0) | length (m) | lap time (s) | mean speed (m/s) | collisions |")
    print("|---|---|---|---|---|")
    for name, length, lap, coll in reference_laps():
        print(f"| {name} | {length:,.0f} | {lap:.2f} | {length / lap:.1f} | {coll} |")
    ok = d_sps >= 10_000 and d_sps >= 10 * h_sps and r_fps >= 300
    print("targets (>= 10,000 steps/s, >= 10x highway-env, >= 300 frames/s):", "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
