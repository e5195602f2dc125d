"""The reference driver with the options that shape its DAgger labels (``--imitate-box-line``,
``--imitate-pass-side``, ``--imitate-pass-line``) against the reference as it drives: does it still pass every builtin
drivesim scenario it passes, and does it lap a world's validation tracks as cleanly and as fast?

    python bench/reference_labels.py --world bench/results/robust_s18/haz_world.json --tracks 40

Printed per variant: the builtin scenarios it passes on every seed (and any it passes that the
default fails, or the reverse), then its clean laps on ``--tracks`` validation tracks (generator
seeds 1,000,000 and up, the world's randomisation drawn alike for every variant) and its mean lap
time over the tracks every variant laps cleanly, as a ratio to the default's.
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import numpy as np

import drivesim
from drivesim.evaluation import HELDOUT_SEED_START, heldout_tracks, lap_trials
from hazard_share import read_world
from scenarios import Driver
from scenarios.registry import builtin_names, get_scenario
from scenarios.runner import run_scenario

VARIANTS = {
    "default": {},
    "box_line=margin": {"box_line": "margin"},
    "pass_side=left": {"pass_side": "left"},
    "both": {"box_line": "margin", "pass_side": "left"},
    "pass_line=tracking": {"pass_line": "tracking"},
    "both+tracking": {"box_line": "margin", "pass_side": "left", "pass_line": "tracking"},
    "both+memoryless": {"box_line": "margin", "pass_side": "left", "pass_line": "memoryless"},
    "car_braking=held": {"car_braking": "held"},
    "both+memoryless+held": {"box_line": "margin", "pass_side": "left", "pass_line": "memoryless", "car_braking": "held"},
    "both+memoryless+held+pace": {"box_line": "margin", "pass_side": "left", "pass_line": "memoryless", "car_braking": "held",
                                  "lat_accel": 0.8, "brake_accel": 0.6},
}


def builtin_passes(kwargs: dict) -> dict[str, bool]:
    """Per builtin drivesim scenario: whether the reference with ``kwargs`` passes it on every seed."""
    driver = Driver("reference", functools.partial(drivesim.ReferenceDriver, **kwargs))
    out = {}
    for name in builtin_names():
        scenario = get_scenario(name)
        if scenario.family == "drivesim":
            out[name] = all(not run_scenario(scenario, seed, driver).criteria_failures for seed in scenario.seeds)
    return out


def world_trials(kwargs: dict, world: dict, count: int) -> list[dict]:
    settings = {k: v for k, v in world.items() if k != "track_generator"}  # the tracks are given
    return [t.to_dict() for t in lap_trials(functools.partial(drivesim.ReferenceDriver, **kwargs),
                                            heldout_tracks(count, HELDOUT_SEED_START),
                                            env_id="drivesim/RandomTrack-v0", **settings)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="RandomTrack-v0 settings: a JSON table, or a file holding one")
    ap.add_argument("--tracks", type=int, default=40)
    ap.add_argument("--variants", default=",".join(VARIANTS), metavar="NAME,...",
                    help=f"which to drive (the default always): {', '.join(VARIANTS)}")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    chosen = ["default"] + [n for n in args.variants.split(",") if n and n != "default"]
    unknown = [n for n in chosen if n not in VARIANTS]
    if unknown:
        ap.error(f"--variants: no variant {', '.join(map(repr, unknown))}; there are {', '.join(VARIANTS)}")
    world = read_world(ap, args.world)
    if args.tracks <= 0:
        ap.error("--tracks must be positive")
    results = {}
    for name in chosen:
        kwargs = VARIANTS[name]
        results[name] = {"builtin": builtin_passes(kwargs), "trials": world_trials(kwargs, world, args.tracks)}
        print(f"{name}: done", flush=True)
    clean = {n: [t["completed"] and not t["collisions"] for t in r["trials"]] for n, r in results.items()}
    every = [all(c[i] for c in clean.values()) for i in range(args.tracks)]
    base = results["default"]
    print(f"\n| variant | builtin passed (every seed) | differs from default | clean laps of {args.tracks} | "
          f"lap time / default's ({sum(every)} tracks all laps clean) |\n|---|---|---|---|---|")
    for name, r in results.items():
        passed = [s for s, ok in r["builtin"].items() if ok]
        differs = [s for s in r["builtin"] if r["builtin"][s] != base["builtin"][s]]
        ratio = np.mean([r["trials"][i]["lap_time"] / base["trials"][i]["lap_time"]
                         for i in range(args.tracks) if every[i]])
        print(f"| {name} | {len(passed)}/{len(r['builtin'])} | {', '.join(differs) or 'none'} | "
              f"{sum(clean[name])} | {ratio:.4f} |")
    if args.json:
        args.json.write_text(json.dumps({"world": world, "tracks": args.tracks, "results": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
