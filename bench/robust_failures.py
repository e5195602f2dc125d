"""Why a driver fails in the randomised world: on held-out tracks (validation by default, so
that what is learnt here does not tune on the test tracks), what each failed lap hit and in
what state, and the driver's error against the reference driver's action, per action and by
situation (a box ahead, a car near, a clear road), on the states the driver itself reaches.

    .venv/bin/python bench/robust_failures.py --checkpoint pretrained --tracks 100 \
        --env-kwargs '{"observe_motion": true, "ray_hit_info": true, "observe_grip": true, "num_rays": 64, "observe_route": true, "observe_objects": 4, "object_range": 90.0, "observe_width": true}' \
        [--workers 2] [--json bench/results/robust_objects/shipped_failures.json]

A failed lap is one that ends with a collision, or without a lap (truncated: stuck). The
error is the squared difference between the driver's action and the reference driver's on
every state of every trial (what DAgger's on-policy loss measures; the reference driver reads
the true world). Episode seed 0 and ``randomize="full"`` unless ``--randomize`` says otherwise:
every driver meets the same draws as in ``bench/robust_driver.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from drivesim.evaluation import HELDOUT_SEED_START, TEST_SEED_START, heldout_tracks, randomized_settings  # noqa: E402

#: a box this far ahead along the road, or a car this far ahead or behind, makes a state "box ahead" / "car near"
BOX_AHEAD, CAR_AHEAD, CAR_BEHIND = 45.0, 45.0, 10.0
SITUATIONS = ("all", "box ahead", "car near", "clear")


def trial(job: tuple) -> dict:
    """One lap trial of the checkpoint on ``track``: the failure (if any) and the per-state errors by situation."""
    checkpoint, track, settings = job
    import gymnasium as gym
    import torch

    import agents
    from drivesim import ReferenceDriver, fixed_track_env
    from drivesim.config import readings_mismatch
    from drivesim_cli.checkpoints import resolve_checkpoint

    torch.set_num_threads(1)
    policy = agents.load_policy(resolve_checkpoint(checkpoint))
    gym_id, kwargs = fixed_track_env("drivesim/Track-v0", settings, track)
    env = gym.make(gym_id, **kwargs)
    sim = env.unwrapped
    problem = readings_mismatch(policy.env_kwargs or {}, sim.config)
    if problem:
        raise SystemExit(f"{checkpoint} was {problem}: give its readings in --env-kwargs")
    obs, info = env.reset(seed=0)
    reference = ReferenceDriver(env)
    reference.reset()
    L = sim.track.length
    boxes = np.array([sim.track.project(o.x, o.y)[1] for o in sim.obstacles])
    sums = {k: np.zeros(2) for k in SITUATIONS}
    counts = dict.fromkeys(SITUATIONS, 0)
    terminated = truncated = False
    while True:
        label, action = reference(obs), policy(obs)
        s = sim.progress.s
        box = bool(len(boxes)) and bool(np.any((boxes - s) % L < BOX_AHEAD))
        fleet = sim.fleet
        car = fleet is not None and bool(np.any(((fleet.s - s) % L < CAR_AHEAD) | ((s - fleet.s) % L < CAR_BEHIND)))
        err = (np.asarray(action, float) - label) ** 2
        for key, on in (("all", True), ("box ahead", box), ("car near", car), ("clear", not (box or car))):
            if on:
                sums[key] += err
                counts[key] += 1
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated or info["laps"] >= 1:
            break
    out = {"track": track, "lapped": bool(info["laps"] >= 1 and info["collisions"] == 0),
           "error_sums": {k: v.tolist() for k, v in sums.items()}, "states": counts}
    if not out["lapped"]:
        x, y = sim.car.body.position
        _, _, offset = sim.track.project(x, y)
        hit = [k for k, v in info.get("collisions_by", {}).items() if v]
        out.update(hit=hit[0] if hit else ("stuck" if truncated else "?"), speed=float(sim.car.speed),
                   offset=float(offset), width=float(sim.track.width), friction=float(sim.car.friction),
                   obstacles=len(sim.obstacles), cars=0 if fleet is None else int(fleet.n),
                   progress=float(info["lap_progress"]))
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="pretrained")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--track-set", choices=("validation", "test"), default="validation")
    ap.add_argument("--randomize", default="full", help="a preset name or a JSON table")
    ap.add_argument("--env-kwargs", default="{}", help="JSON: the checkpoint's readings, as for bench/robust_driver.py")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    randomize = json.loads(args.randomize) if args.randomize.strip().startswith("{") else args.randomize
    settings = randomized_settings(json.loads(args.env_kwargs), randomize)
    start = HELDOUT_SEED_START if args.track_set == "validation" else TEST_SEED_START
    jobs = [(args.checkpoint, t, settings) for t in heldout_tracks(args.tracks, start)]
    with ProcessPoolExecutor(max(1, args.workers), mp_context=multiprocessing.get_context("spawn")) as pool:
        trials = list(pool.map(trial, jobs))
    failed = [t for t in trials if not t["lapped"]]
    print(f"{args.checkpoint}: {len(trials) - len(failed)}/{len(trials)} clean laps on the {args.track_set} tracks "
          f"(randomize={args.randomize})\n")
    kinds = {}
    for t in failed:
        kinds.setdefault(t["hit"], []).append(t)
    print("| failed by | laps | mean speed at the end (m/s) | of them at under 2 m/s |\n|---|---|---|---|")
    for kind, ts in sorted(kinds.items(), key=lambda kv: -len(kv[1])):
        speeds = [t["speed"] for t in ts]
        print(f"| {kind} | {len(ts)} | {np.mean(speeds):.1f} | {sum(abs(v) < 2.0 for v in speeds)} |")
    errors = {}
    print("\n| states | share | steering error | throttle error |\n|---|---|---|---|")
    total = sum(t["states"]["all"] for t in trials)
    for key in SITUATIONS:
        n = sum(t["states"][key] for t in trials)
        sums = np.sum([t["error_sums"][key] for t in trials], axis=0)
        steer, throttle = (sums / n).tolist() if n else (math.nan, math.nan)
        errors[key] = {"share": n / total, "steering": steer, "throttle": throttle}
        print(f"| {key} | {n / total:.2f} | {steer:.4f} | {throttle:.4f} |")
    if args.json:
        from drivesim.atomic import atomic_write

        with atomic_write(args.json) as fh:
            fh.write(json.dumps({"command": " ".join(sys.argv), "clean_laps": 1 - len(failed) / len(trials),
                                 "errors": errors, "failures": failed}, indent=1) + "\n")


if __name__ == "__main__":
    main()
