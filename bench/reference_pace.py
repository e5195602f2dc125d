"""The reference driver at another pace (``ReferenceDriver(lat_accel=..., brake_accel=...)``, the labels of
``drivesim train --imitate-pace``) against the usual one, in the same run: on ``--tracks`` held-out tracks
plain and randomised (``"full"``), and on the builtin drivesim scenarios.

    .venv/bin/python bench/reference_pace.py --pace 0.8,0.6 --tracks 100 --workers 2 [--track-set test] [--json F]

Lap times are judged against the usual reference driver (0.75 of the grip budget in corners, 0.55 when
braking for them). A student fitted to its labels laps 0.5-1 % slower than they do (bench/RESULTS.md,
"A faster pace in the labels"), so faster labels are how a student can lap at 1.0x or less: this says
what the faster labels cost in clean laps before a student is trained on them.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # the worker processes are the parallelism
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import drivesim  # noqa: E402
from drivesim.evaluation import (HELDOUT_SEED_START, TEST_SEED_START, heldout_tracks, parallel_lap_trials,  # noqa: E402
                                 randomized_settings, relative_lap_times)
from drivesim_cli.imitate import pace  # noqa: E402  (--imitate-pace's own argparse type)

#: the usual reference driver's pace (its own defaults), as it drives and as lap times are judged
USUAL_PACE = tuple(inspect.signature(drivesim.ReferenceDriver).parameters[name].default
                   for name in ("lat_accel", "brake_accel"))


def _driver(corner: float, brake: float):
    return functools.partial(drivesim.ReferenceDriver, lat_accel=corner, brake_accel=brake)


def on_tracks(corner: float, brake: float, tracks: list[str], workers: int) -> dict[str, dict]:
    """Plain and ``"full"``: clean laps of both drivers, and the mean lap time of the faster one
    over the usual one's on the tracks both lapped."""
    out = {}
    for world in ("none", "full"):
        settings = randomized_settings({}, world)
        usual = parallel_lap_trials(drivesim.ReferenceDriver, tracks, workers, **settings)
        other = parallel_lap_trials(_driver(corner, brake), tracks, workers, **settings)
        ratios = relative_lap_times(other, usual)
        out["plain" if world == "none" else "full"] = {
            "tracks": len(tracks), "usual clean laps": sum(t.completed and not t.collisions for t in usual),
            "clean laps": sum(t.completed and not t.collisions for t in other),
            "lap time / usual": sum(ratios) / len(ratios) if ratios else math.nan}
    return out


def on_scenarios(corner: float, brake: float) -> dict[str, dict]:
    """Every builtin drivesim scenario on each of its seeds: both drivers' status and lap time."""
    from scenarios.registry import load_suite
    from scenarios.runner import run_scenario

    out = {}
    for scenario in load_suite("builtin").scenarios:
        if scenario.family != "drivesim":
            continue
        rows = []
        for seed in scenario.seeds:
            usual, other = (run_scenario(scenario, seed, driver) for driver in ("reference", _driver(corner, brake)))
            rows.append({"seed": seed, "usual": usual.status, "usual lap time": usual.metrics.get("lap_time"),
                         "status": other.status, "lap time": other.metrics.get("lap_time"),
                         "failures": other.criteria_failures})
        out[scenario.name] = rows
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pace", type=pace, required=True, metavar="CORNER,BRAKE")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--track-set", choices=("validation", "test"), default="validation")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-scenarios", action="store_true", help="only the held-out tracks")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.tracks < 1:
        ap.error("--tracks must be at least 1")
    corner, brake = args.pace
    first = HELDOUT_SEED_START if args.track_set == "validation" else TEST_SEED_START
    result = {"pace": [corner, brake], "usual pace": list(USUAL_PACE), "track set": args.track_set,
              "tracks": on_tracks(corner, brake, heldout_tracks(args.tracks, first), args.workers)}
    print(f"## the reference driver at {corner:g},{brake:g} against {USUAL_PACE[0]:g},{USUAL_PACE[1]:g} "
          f"({args.tracks} {args.track_set} tracks)\n")
    print("| world | usual: clean laps | this pace: clean laps | lap time / usual |\n|---|---|---|---|")
    for world, row in result["tracks"].items():
        print(f"| {world} | {row['usual clean laps']} | {row['clean laps']} | {row['lap time / usual']:.3f} |")
    if not args.no_scenarios:
        result["scenarios"] = on_scenarios(corner, brake)
        print("\n| builtin scenario | usual: passes, lap time | this pace: passes, lap time |\n|---|---|---|")
        for name, rows in result["scenarios"].items():
            def cell(status, key):
                times = sorted({r[key] for r in rows if r[key] is not None})
                return (f"{sum(r[status] in ('pass', 'xpass') for r in rows)} of {len(rows)}, "
                        + ("-".join(f"{t:.2f}" for t in (times[0], times[-1])) + " s" if times else "no lap"))
            print(f"| {name} | {cell('usual', 'usual lap time')} | {cell('status', 'lap time')} |")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, allow_nan=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
