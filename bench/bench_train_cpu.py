"""What a training step costs, in CPU and in wall time: the driving preset (``hybrid`` on
``drivesim/RandomTrack-v0``) collecting and learning in turn (``collection = "sequential"``)
and collecting in a second process while learning (``"overlapped"``), against SB3 PPO with
bench/bench_driving.py's settings (the ppo preset's: 8 envs x 128, 10 epochs of 256), in the
same run, one after the other.

Each learner trains ``--warmup`` steps first (process start, numba's cache, the first
tracks), then ``--steps`` more; the figures are per 1,024 env steps (one rollout) over those:
CPU seconds of the learner process and of the collector process (read from /proc), and wall
time. On a machine whose CPU is shared out per session (Linux autogroup), CPU per step is
what sets the speed; with an idle second core, the overlapped wall time is about the larger
of the two processes' CPU.

    python bench/bench_train_cpu.py --steps 40960 --rounds 2
    python bench/bench_train_cpu.py --learners sequential,sb3-ppo --set '{"batch_size": 1024}'

``--set`` overrides the hybrid's preset (both collection modes); ``--learners`` picks the rows.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
import drivesim  # noqa: E402,F401  (registers the ids)
from agents import pipeline  # noqa: E402

train_module = importlib.import_module("agents.train")  # the module (agents.train is also the function)

ENV = "drivesim/RandomTrack-v0"
TICK = os.sysconf("SC_CLK_TCK")


def process_cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def ours(collection: str, warmup: int, steps: int, overrides: dict | None = None) -> dict:
    marks = []
    made = {}
    real_init = train_module._Run.__init__

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        made["collector"] = self.collector

    def mark(state):
        col = made["collector"]
        child = process_cpu(col._process.pid) if isinstance(col, pipeline.OverlappedCollector) else 0.0
        marks.append((state.steps, time.process_time(), child, time.perf_counter()))

    train_module._Run.__init__ = init
    try:
        agents.train(ENV, "hybrid", seed=0, steps=warmup + steps, progress=False, tensorboard=False,
                     overrides={**(overrides or {}), "collection": collection}, callback=mark, callback_every=warmup)
    finally:
        train_module._Run.__init__ = real_init
    (s0, p0, c0, w0), (s1, p1, c1, w1) = marks[0], marks[-1]
    n = (s1 - s0) / 1024  # per 1,024 env steps, whatever the rollout shape
    return {"learner_cpu": (p1 - p0) / n, "collector_cpu": (c1 - c0) / n, "wall": (w1 - w0) / n}


def sb3(warmup: int, steps: int) -> dict:
    from bench_driving import sb3_ppo

    model, venv = sb3_ppo(0)
    model.learn(total_timesteps=warmup)
    p0, w0 = time.process_time(), time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    n = steps / 1024
    venv.close()
    return {"learner_cpu": (time.process_time() - p0) / n, "collector_cpu": 0.0, "wall": (time.perf_counter() - w0) / n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40_960)
    ap.add_argument("--warmup", type=int, default=10_240)
    ap.add_argument("--rounds", type=int, default=1, help="repeat the learners this many times")
    ap.add_argument("--learners", default="sequential,overlapped,sb3-ppo",
                    help="rows, in this order: sequential, overlapped (the hybrid preset's collection modes), sb3-ppo")
    ap.add_argument("--set", type=json.loads, default=None, metavar="JSON",
                    help='overrides of the hybrid preset, e.g. \'{"batch_size": 1024}\'')
    args = ap.parse_args()
    wanted = args.learners.split(",")
    if not set(wanted) <= {"sequential", "overlapped", "sb3-ppo"}:
        ap.error(f"--learners: unknown {sorted(set(wanted) - {'sequential', 'overlapped', 'sb3-ppo'})}")
    torch.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    autogroup = Path("/proc/sys/kernel/sched_autogroup_enabled")
    print(f"autogroup scheduling: {autogroup.read_text().strip() if autogroup.exists() else 'n/a'}; "
          f"{os.cpu_count()} cores, this process may run on {sorted(os.sched_getaffinity(0))}; hybrid overrides: {args.set}", flush=True)
    print(f"{'learner':22s} {'learner CPU ms':>15s} {'collector CPU ms':>17s} {'total CPU ms':>13s} {'wall ms':>8s}  "
          f"(per 1,024 steps)  load average")
    for _ in range(args.rounds):
        rows = {}
        runs = {"sequential": ("hybrid sequential", lambda: ours("sequential", args.warmup, args.steps, args.set)),
                "overlapped": ("hybrid overlapped", lambda: ours("overlapped", args.warmup, args.steps, args.set)),
                "sb3-ppo": ("sb3-ppo", lambda: sb3(args.warmup, args.steps))}
        for name, run in (runs[w] for w in wanted):
            r = rows[name] = run()
            total = r["learner_cpu"] + r["collector_cpu"]
            print(f"{name:22s} {1000 * r['learner_cpu']:15.0f} {1000 * r['collector_cpu']:17.0f} {1000 * total:13.0f} "
                  f"{1000 * r['wall']:8.0f}  {os.getloadavg()[0]:.1f}", flush=True)
        if "sb3-ppo" not in rows:
            continue
        base = rows["sb3-ppo"]
        for name in (n for n in ("hybrid sequential", "hybrid overlapped") if n in rows):
            r = rows[name]
            idle = (f"; if the second core were idle (wall = the larger process's CPU, computed, not measured): "
                    f"{base['learner_cpu'] / max(r['learner_cpu'], r['collector_cpu']):.2f}x") if r["collector_cpu"] else ""
            print(f"  {name} against SB3 PPO: {base['learner_cpu'] / (r['learner_cpu'] + r['collector_cpu']):.2f}x less CPU "
                  f"per step, {base['wall'] / r['wall']:.2f}x the wall-clock speed{idle}")


if __name__ == "__main__":
    main()
