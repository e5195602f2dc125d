"""Traffic benchmark (issue 10): drivesim ``Track-v0`` with 0, 4, 8, 16 and 32 traffic cars
against highway-env ``racetrack-v0`` (which has traffic too) in the same run.

    python bench/bench_traffic.py [--repeat 3] [--steps 20000] [--highway-steps 1500] [--cars 0 4 8 16 32]

Both envs are made with ``gymnasium.make`` (default wrappers on) and driven by random actions
(drivesim: mostly forward, as in ``bench_sim.py``), resets included, no rendering. drivesim:
track ``oval`` (714 m), 16 rays, physics 60 Hz, policy 20 Hz, ``traffic=N`` (N cars of the
default behaviour spread round the track; the rays see them). highway-env: ``racetrack-v0``
with ``LidarObservation`` and ``ContinuousAction``. Each figure is the best of ``--repeat``
runs (the machine is shared), the median beside it; the runs of the different car counts
are interleaved so that a burst of load hits them alike.

Targets: 8 cars >= 10,000 steps/s and >= 10x highway-env; the cost of traffic about linear in
the number of cars (the table's last column: microseconds a step per car, over the empty track).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_sim  # noqa: E402  (the same drivesim and highway-env measurements as bench_sim)


def bench_drivesim(cars: int, steps: int, seed: int = 0) -> tuple[float, float, float]:
    """``(steps/s with resets, us a step without them, resets per 1000 steps)`` on the oval
    with ``cars`` traffic cars, after 200 unmeasured steps (the traffic kernels are compiled,
    or loaded from numba's cache, once). Random driving meets more cars in denser traffic, so
    it crashes and resets more often: the step cost without resets is the per-car cost."""
    stats: dict = {}
    sps = bench_sim.bench_drivesim(steps, seed, warmup=200, stats=stats, traffic=cars)[0]
    step_us = (steps / sps - stats["reset_wall"]) / steps * 1e6
    return sps, step_us, 1000 * stats["resets"] / steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20000, help="drivesim steps per run")
    ap.add_argument("--highway-steps", type=int, default=1500, help="highway-env steps per run")
    ap.add_argument("--cars", type=int, nargs="+", default=[0, 4, 8, 16, 32])
    args = ap.parse_args(argv)

    runs: dict[int, list[tuple[float, float, float]]] = {n: [] for n in args.cars}
    hw: list[float] = []
    for _ in range(args.repeat):
        for n in args.cars:
            runs[n].append(bench_drivesim(n, args.steps))
        hw.append(bench_sim.bench_highway(args.highway_steps)[0])
    best = {n: max(v) for n, v in runs.items()}  # the run with the most steps/s
    h_best = max(hw)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores, load average {load:.2f}, best of {args.repeat}")
    print(f"highway-env racetrack-v0 (Lidar, ContinuousAction): {h_best:,.0f} steps/s (median {statistics.median(hw):,.0f})")
    print()
    print("| traffic cars | steps/s, resets included (best; median) | x highway-env | resets / 1000 steps "
          "| us a step without resets (best) | extra us per car over 0 cars |")
    print("|---|---|---|---|---|---|")
    step0 = min(r[1] for r in runs[0]) if 0 in runs else None
    for n in args.cars:
        sps, _, resets = best[n]
        step_us = min(r[1] for r in runs[n])
        per_car = "" if not n or step0 is None else f"{(step_us - step0) / n:.2f}"
        print(f"| {n} | {sps:,.0f}; {statistics.median(r[0] for r in runs[n]):,.0f} | {sps / h_best:.1f}x | "
              f"{resets:.1f} | {step_us:.1f} | {per_car} |")
    if 8 in best:
        ok = best[8][0] >= 10_000 and best[8][0] >= 10 * h_best
        print(f"targets (8 cars: >= 10,000 steps/s and >= 10x highway-env): {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
