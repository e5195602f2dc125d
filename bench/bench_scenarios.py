"""Time the shipped scenario suite through the CLI, as CI runs it.

    .venv/bin/python bench/bench_scenarios.py [--suite builtin] [--repeats 1]

Runs, each as a fresh ``drivesim regress`` process (so start-up, imports and worker
spawning are counted): the reference driver on 2 workers (the budget: under 2 minutes on
2 cores), the same on 1 worker (the anchor: the parallel speed-up is their ratio), and the
random driver on 2 workers (which must fail). Prints a Markdown table for bench/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUDGET_S = 120.0


def run(suite: str, driver: str, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        cmd = [sys.executable, "-m", "drivesim_cli", "regress", "--suite", suite, "--driver", driver,
               "--workers", str(workers), "--json", str(out), "-q"]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        data = json.loads(out.read_text()) if out.exists() else {}
    return {"driver": driver, "workers": workers, "wall": wall, "cpu": cpu, "rc": proc.returncode,
            "runs": len(data.get("runs", [])), "scenarios": len({r["scenario"] for r in data.get("runs", [])}),
            "counts": data.get("counts", {}),
            "failed_scenarios": sorted({f["run"].split("/")[0] for f in data.get("failures", [])}),
            "tail": proc.stdout.strip().splitlines()[-3:]}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="builtin")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = []
    for _ in range(args.repeats):
        rows.append(run(args.suite, "reference", 2))
        rows.append(run(args.suite, "reference", 1))
        rows.append(run(args.suite, "random", 2))
    best = {}
    for r in rows:
        key = (r["driver"], r["workers"])
        if key not in best or r["wall"] < best[key]["wall"]:
            best[key] = r
    ref2, ref1, rnd = best[("reference", 2)], best[("reference", 1)], best[("random", 2)]
    print(f"suite `{args.suite}` ({ref2['runs']} runs), {os.cpu_count()} cores, load average {load:.1f} at start, "
          f"best of {args.repeats}")
    print()
    print("| command | wall time | CPU time (all processes) | exit | result |")
    print("|---|---|---|---|---|")
    for r in (ref2, ref1, rnd):
        counts = ", ".join(f"{n} {k.lower()}" for k, n in sorted(r["counts"].items()) if n)
        print(f"| `drivesim regress --suite {args.suite} --driver {r['driver']} --workers {r['workers']}` "
              f"| {r['wall']:.1f} s | {r['cpu']:.1f} s | {r['rc']} | {counts} |")
    print()
    print(f"budget ratio (reference, 2 workers / 120 s): {ref2['wall'] / BUDGET_S:.2f}; "
          f"parallel speed-up (1 worker / 2 workers): {ref1['wall'] / ref2['wall']:.2f}x")
    print(f"random driver failed scenarios: {len(rnd['failed_scenarios'])} of "
          f"{rnd['scenarios']}: {', '.join(rnd['failed_scenarios'])}")
    ok = ref2["rc"] == 0 and ref2["wall"] < BUDGET_S and rnd["rc"] == 1
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
