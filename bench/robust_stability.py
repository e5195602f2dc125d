"""Is the robust recipe's learning stable (issue 11)? Every round's driver of one or more DAgger runs
(``drivesim train --imitate ... --imitate-keep-rounds`` keeps ``imitation-round<k>.pt``, one per 100k
labelled steps on the recipe's budget), judged on the same held-out randomised tracks:

    .venv/bin/python bench/robust_stability.py --runs runs/robust/driver,runs/robust-seed2/driver \
        --tracks 100 --workers 2 [--json out.json] [--plot out.png]     # in the first run's readings

For each run: the clean-lap rate after every round, the first round at or above ``--target``
(default 0.9, the issue's), and the worst later evaluation's drop below the target. The issue's
target is that no later evaluation falls more than 10 points below it (``--max-drop``). Validation
tracks by default (generator seeds 1,000,000 and up), so the test tracks stay unseen. Episode seed
0 and ``randomize="full"`` unless ``--randomize`` says otherwise: every round meets the same draws,
as in ``bench/robust_driver.py``. The reference driver's rate on the same tracks is printed beside
them. ``--plot`` draws each run's curve with the target and the reference.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # the worker processes are the parallelism
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import agents  # noqa: E402
from randomized_reference import parse_randomize, reference_trials  # noqa: E402
from robust_driver import CheckpointDriver, checkpoint_readings  # noqa: E402

from drivesim.evaluation import (HELDOUT_SEED_START, TEST_SEED_START, heldout_tracks, parallel_lap_trials,  # noqa: E402
                                 randomized_settings, summary)

ROUND_FILE = re.compile(r"imitation-round(\d+)\.pt$")


def round_checkpoints(run: Path) -> list[tuple[int, Path]]:
    """A run directory's ``imitation-round<k>.pt`` files, by round; a clear error when it has none."""
    if not run.is_dir():
        raise SystemExit(f"robust_stability: --runs {run}: not a directory")
    rounds = sorted((int(m.group(1)), p) for p in run.iterdir() if (m := ROUND_FILE.search(p.name)))
    if not rounds:
        raise SystemExit(f"robust_stability: --runs {run}: no imitation-round<k>.pt in it (train with "
                         "--imitate-keep-rounds)")
    return rounds


def stability(curve: list[float], target: float) -> dict[str, Any]:
    """The first round index at or above ``target`` (None: never), and the worst later evaluation
    (from that round on) with its drop below the target (0 when none falls below it)."""
    first = next((i for i, c in enumerate(curve) if c >= target), None)
    if first is None:
        return {"first_at_target": None, "worst_after": None, "drop_below_target": None}
    worst = min(curve[first:])
    return {"first_at_target": first, "worst_after": worst, "drop_below_target": max(0.0, target - worst)}


def points(share: float) -> str:
    n = round(100 * share)
    return f"{n} point" + ("" if n == 1 else "s")


def plot(path: Path, runs: dict[str, dict[str, Any]], reference: float, target: float, max_drop: float,
         title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, r in runs.items():
        label = "/".join(Path(name).parts[-2:])  # e.g. orngw/driver: the run and its recipe's directory
        ax.plot([s / 1e6 for s in r["labelled_steps"]], [100 * c for c in r["completion"]], marker="o", label=label)
    ax.axhline(100 * target, color="k", linestyle="--", linewidth=1, label=f"target {target:.0%}")
    ax.axhline(100 * (target - max_drop), color="k", linestyle=":", linewidth=1, label=f"{points(max_drop)} below it")
    ax.axhline(100 * reference, color="tab:gray", linewidth=1, label=f"reference driver {reference:.0%}")
    ax.set_xlabel("labelled steps (millions)")
    ax.set_ylabel("clean laps (%)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", required=True, help="DAgger run directories, comma-separated")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--track-set", choices=("test", "validation"), default="validation")
    ap.add_argument("--randomize", default="full", help="the randomised world: a preset name or a JSON table")
    ap.add_argument("--env-kwargs", default=None, help="JSON: the world's settings (default: the first run's last "
                                                        "round's readings, its observation settings)")
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--max-drop", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args()
    if not 0 < args.target <= 1 or not 0 <= args.max_drop <= 1:
        ap.error("--target must be in (0, 1] and --max-drop in [0, 1]")
    names = [r.strip() for r in args.runs.split(",")]
    if not all(names):  # before Path(): Path("") is the current directory
        ap.error(f"--runs {args.runs!r} names an empty run")
    runs = [Path(r) for r in names]
    checkpoints = {str(r): round_checkpoints(r) for r in runs}  # every bad run fails before any lap
    base = json.loads(args.env_kwargs) if args.env_kwargs is not None else checkpoint_readings(checkpoints[str(runs[0])][-1][1])
    spec = parse_randomize(args.randomize)
    first = TEST_SEED_START if args.track_set == "test" else HELDOUT_SEED_START
    tracks = heldout_tracks(args.tracks, first)
    world = randomized_settings(base, spec)
    reference = summary(reference_trials(spec, args.tracks, args.workers, base, first=first))["completion"]
    print(f"reference driver: {reference:.0%} clean laps on {args.tracks} {args.track_set} tracks, "
          f"randomize={json.dumps(spec)}", flush=True)
    results: dict[str, Any] = {"command": " ".join(sys.argv), "tracks": [tracks[0], tracks[-1]], "target": args.target,
                               "max_drop": args.max_drop, "reference_completion": reference, "runs": {}}
    for run, rounds in checkpoints.items():
        curve, steps = [], []
        for k, path in rounds:
            t = time.perf_counter()
            driver = CheckpointDriver(str(path))
            driver.paths()  # a bad file fails here, by name
            done = summary(parallel_lap_trials(driver, tracks, args.workers, **world))["completion"]
            steps.append(int(agents.load_checkpoint(path)["counters"]["imitation_steps"]))
            curve.append(done)
            print(f"{run} round {k}: {done:.0%} clean laps ({time.perf_counter() - t:.0f} s)", flush=True)
        results["runs"][run] = {"rounds": [k for k, _ in rounds], "labelled_steps": steps, "completion": curve,
                                **stability(curve, args.target)}
    print(f"\n| run | {' | '.join(f'r{k}' for k in range(1, max(len(r) for r in checkpoints.values()) + 1))} "
          f"| first at {args.target:.0%} | worst after | drop below |")
    print("|---" * (4 + max(len(r) for r in checkpoints.values())) + "|")
    for run, r in results["runs"].items():
        at = "never" if r["first_at_target"] is None else f"round {r['rounds'][r['first_at_target']]}"
        worst = "-" if r["worst_after"] is None else f"{r['worst_after']:.0%}"
        drop = "-" if r["drop_below_target"] is None else points(r["drop_below_target"])
        print(f"| {run} | {' | '.join(f'{c:.0%}' for c in r['completion'])} | {at} | {worst} | {drop} |")
    reached = [r for r in results["runs"].values() if r["first_at_target"] is not None]
    worst_drop = max((r["drop_below_target"] for r in reached), default=None)
    results["worst_drop"] = worst_drop
    met = bool(reached) and len(reached) == len(results["runs"]) and worst_drop <= args.max_drop + 1e-9
    results["met"] = met
    print(f"\n- [{'x' if met else ' '}] every run reaches {args.target:.0%} and none falls more than "
          f"{100 * args.max_drop:.0f} points below it later (runs reaching it: {len(reached)} of {len(results['runs'])}; "
          f"worst drop: {'-' if worst_drop is None else points(worst_drop)})")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    if args.plot:
        plot(args.plot, results["runs"], reference, args.target, args.max_drop,
             f"clean laps after each DAgger round, {args.tracks} {args.track_set} tracks, randomize={json.dumps(spec)}")
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
