"""Empty-track speed before and after a change: bench_sim's drivesim measurement (6,000 steps,
random actions, resets included) in alternating fresh processes, the "before" ones importing
drivesim from an exported older tree.

    git archive COMMIT drivesim | tar -x -C /tmp/pre     # the tree to compare with
    python bench/ab_empty_track.py --rounds 10 [--before /tmp/pre]

Alternating the two in short runs lets a burst of load on the shared machine hit both alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

BENCH = os.path.dirname(os.path.abspath(__file__))


def one_run(before: str | None, steps: int) -> float:
    check = f"assert drivesim.__file__.startswith({before!r}), drivesim.__file__; " if before else ""
    code = (f"import sys; sys.path.insert(0, {BENCH!r}); import bench_sim, drivesim; {check}"
            f"print(bench_sim.bench_drivesim({steps})[0])")
    env = {**os.environ, **({"PYTHONPATH": before} if before else {})}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd="/tmp", check=True)
    return float(out.stdout.strip())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--before", default="/tmp/pre", help="directory holding the older drivesim/ package")
    args = ap.parse_args(argv)
    res: dict[str, list[float]] = {"before": [], "after": []}
    for _ in range(args.rounds):
        res["before"].append(one_run(os.path.abspath(args.before), args.steps))
        res["after"].append(one_run(None, args.steps))
    for name, v in res.items():
        print(f"{name}: best {max(v):,.0f}, median {statistics.median(v):,.0f} steps/s ({', '.join(f'{x:,.0f}' for x in v)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
