"""What ``drivesim regress --report`` costs: the suite against building its report, and the
per-step trajectory recording against runs without it.

    .venv/bin/python bench/bench_report.py [--suite builtin] [--driver random] [--workers 2]

1. The suite, run in this process's worker pool with ``record=True`` (what ``--report``
   runs), timed: wall and CPU time of this process and its children.
2. Its report (pictures of every run, clips of the failing ones) built from that result,
   timed the same way; the report's size on disk.
3. The anchor for the recording's cost: ``lap-flow`` with the reference driver, 20 runs
   interleaved with and without the recorder and graded metrics (the best of each).
Prints a Markdown table for bench/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def timed(f):
    w, c = time.perf_counter(), cpu()
    out = f()
    return out, time.perf_counter() - w, cpu() - c


def recording_overhead(n: int = 20) -> tuple[float, float]:
    import scenarios
    from scenarios import runner

    sc = scenarios.get_scenario("lap-flow")

    class NoRecorder:
        def __init__(self, env, keep_rays=False):
            self.car_size = (4.5, 1.8)

        def reset(self, info, obs=None):
            pass

        def step(self, info, obs=None):
            pass

    real = runner.TrajectoryRecorder, runner.graded_metrics
    on, off = [], []
    for _ in range(n):
        runner.TrajectoryRecorder, runner.graded_metrics = real
        t = time.perf_counter()
        runner.run_scenario(sc, 0, "reference")
        on.append(time.perf_counter() - t)
        runner.TrajectoryRecorder, runner.graded_metrics = NoRecorder, (lambda *a: {})
        t = time.perf_counter()
        runner.run_scenario(sc, 0, "reference")
        off.append(time.perf_counter() - t)
    runner.TrajectoryRecorder, runner.graded_metrics = real
    return min(on), min(off)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", default="builtin")
    ap.add_argument("--driver", default="random")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--clips", default="failing")
    args = ap.parse_args()

    import scenarios
    from scenarios.html_report import write_report
    from scenarios.runner import run_suite

    suite = scenarios.load_suite(args.suite)
    result, suite_wall, suite_cpu = timed(lambda: run_suite(suite, driver=args.driver, workers=args.workers,
                                                             record=True))
    with tempfile.TemporaryDirectory() as tmp:
        rep, rep_wall, rep_cpu = timed(lambda: write_report(Path(tmp) / "report", result, suite, args.driver,
                                                            clips=args.clips, workers=args.workers))
    with_rec, without = recording_overhead()
    load = os.getloadavg()[0]
    print(f"| `{args.suite}`, driver `{args.driver}`, {args.workers} workers, {len(result.runs)} runs "
          f"(load {load:.1f}) | suite {suite_wall:.1f} s wall, {suite_cpu:.1f} s CPU | report {rep_wall:.1f} s wall, "
          f"{rep_cpu:.1f} s CPU ({rep_cpu / suite_cpu:.2f}x the suite's CPU) | {rep['bytes'] / 1e6:.2f} MB, "
          f"{rep['images']} pictures, {rep['clips']} clips |")
    print(f"| recording, lap-flow reference (best of 20 interleaved) | with {with_rec * 1e3:.1f} ms | without "
          f"{without * 1e3:.1f} ms | overhead {(with_rec / without - 1) * 100:+.1f}% |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
