"""Reset cost of ``drivesim/RandomTrack-v0`` (issue 12): every reset generates a new track and
builds its world, and early in training, when episodes are short, resets weigh on collection.

    python bench/bench_resets.py [--resets 100] [--rounds 5] [--train-steps 200000] [--baseline DIR]

Per call, in milliseconds (mean over ``--resets`` calls, best and median over ``--rounds``):

1. ``generate_track`` on fresh seeds (uncached: its ``lru_cache`` bypassed);
2. ``World(track)`` on those tracks, one alive at a time (the previous one's teardown included);
3. ``env.reset()`` of a lone ``gymnasium.make("drivesim/RandomTrack-v0")``;
4. one sub-env's reset in the batched env (16 sub-envs, ``reset(options={"reset_mask": ...})``,
   which is what its same-step autoreset does: ``DriveEnv.reset`` and the fast path's attach).

``--train-steps N``: also the training loop's speed, the ``hybrid`` preset on ``RandomTrack-v0``
(seed 0, ``agents.train``'s ``train_seconds``, 1 torch thread) over its first ``N`` steps, where
episodes are short and resets many, in each round.

``--baseline DIR``: the same measurements of the drivesim in ``DIR`` (a checkout, e.g. ``git
worktree add /tmp/base main``) in the same run, alternating with this tree's round by round
(ABBA: the machine is shared), and the ratios. Each round runs in a fresh subprocess with
``PYTHONPATH`` set to the tree measured (numba, OpenMP and torch threads = 1); the load
average is printed at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
KINDS = ("generate_track", "World", "lone env.reset", "batched sub-env reset")
TRAIN = "training, steps/s"


def measure(resets: int, round_: int) -> dict[str, float]:
    """One round in this process: ms per call of each kind."""
    import gymnasium as gym
    import numpy as np

    import drivesim  # noqa: F401  (registers the envs)
    from drivesim.tracks import generate_track
    from drivesim.world import World

    generate = generate_track.__wrapped__  # no cache: every call a new track
    seeds = [500_000 + 1000 * round_ + k for k in range(resets)]
    generate(seeds[0])  # warm-up (lazy imports, compiled kernels)
    out = {}
    t = time.perf_counter()
    tracks = [generate(s) for s in seeds]
    out["generate_track"] = (time.perf_counter() - t) / resets * 1e3
    world = World(tracks[0])
    t = time.perf_counter()
    for track in tracks:
        world = World(track)
    out["World"] = (time.perf_counter() - t) / resets * 1e3
    del world
    env = gym.make("drivesim/RandomTrack-v0")
    env.reset(seed=round_)
    t = time.perf_counter()
    for _ in range(resets):
        env.reset()
    out["lone env.reset"] = (time.perf_counter() - t) / resets * 1e3
    env.close()
    envs = gym.make_vec("drivesim/RandomTrack-v0", num_envs=16, vectorization_mode="vector_entry_point")
    envs.reset(seed=round_)
    masks = np.eye(16, dtype=np.bool_)
    t = time.perf_counter()
    for k in range(resets):
        envs.reset(options={"reset_mask": masks[k % 16]})
    out["batched sub-env reset"] = (time.perf_counter() - t) / resets * 1e3
    envs.close()
    out["drivesim"] = str(Path(drivesim.__file__).resolve().parents[1])
    return out


def measure_training(steps: int) -> float:
    """Steps per second of training time of the hybrid preset, seed 0, over ``steps`` steps."""
    import torch

    torch.set_num_threads(1)
    import agents

    result = agents.train("drivesim/RandomTrack-v0", "hybrid", seed=0, steps=steps, progress=False, tensorboard=False)
    return result.steps / result.train_seconds


def run_round(tree: Path, resets: int, round_: int, train_steps: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env.setdefault(var, "1")
    res = subprocess.run([sys.executable, __file__, "--worker", "--resets", str(resets), "--round", str(round_),
                          "--train-steps", str(train_steps)], env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"bench_resets: the round on {tree} failed:\n{res.stderr}")
    got = json.loads(res.stdout.strip().splitlines()[-1])
    if Path(got["drivesim"]) != tree.resolve():
        raise SystemExit(f"bench_resets: asked for drivesim in {tree}, the round imported it from {got['drivesim']}")
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resets", type=int, default=100, help="calls of each kind per round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--train-steps", type=int, default=0,
                    help="also time the preset's training over this many steps (0: no)")
    ap.add_argument("--baseline", type=Path, help="a drivesim checkout to measure in the same run (e.g. main)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--round", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        got = measure(args.resets, args.round)
        if args.train_steps:
            got[TRAIN] = measure_training(args.train_steps)
        print(json.dumps(got))
        return
    if args.baseline is not None and not (args.baseline / "drivesim" / "__init__.py").exists():
        ap.error(f"--baseline {args.baseline}: no drivesim package there")
    trees = {"this tree": HERE} | ({"baseline": args.baseline} if args.baseline else {})
    print(f"load average at start: {os.getloadavg()}")
    got: dict[str, list[dict]] = {name: [] for name in trees}
    for r in range(args.rounds):
        for name, tree in trees.items() if r % 2 == 0 else reversed(trees.items()):  # ABBA: neither always first
            got[name].append(run_round(tree, args.resets, r, args.train_steps))
    print(f"\nms per call, {args.resets} calls a round, best of {args.rounds} rounds (median):")
    head = " | ".join(f"{name} ({tree})" for name, tree in trees.items())
    print(f"| what | {head} |" + (" ratio baseline / this tree (best, medians) |" if args.baseline else ""))
    print("|---|" + "---|" * len(trees) + ("---|" if args.baseline else ""))
    for kind in KINDS:
        best = {name: min(g[kind] for g in rounds) for name, rounds in got.items()}
        med = {name: statistics.median(g[kind] for g in rounds) for name, rounds in got.items()}
        cells = " | ".join(f"{best[n]:.2f} ({med[n]:.2f})" for n in trees)
        ratio = (f" {best['baseline'] / best['this tree']:.2f}x ({med['baseline'] / med['this tree']:.2f}x) |"
                 if args.baseline else "")
        print(f"| {kind} | {cells} |{ratio}")
    if args.train_steps:  # a speed: higher is better, the ratio this tree / baseline
        best = {name: max(g[TRAIN] for g in rounds) for name, rounds in got.items()}
        med = {name: statistics.median(g[TRAIN] for g in rounds) for name, rounds in got.items()}
        cells = " | ".join(f"{best[n]:,.0f} ({med[n]:,.0f})" for n in trees)
        ratio = (f" this tree / baseline {best['this tree'] / best['baseline']:.2f}x "
                 f"({med['this tree'] / med['baseline']:.2f}x) |" if args.baseline else "")
        print(f"| {TRAIN}, first {args.train_steps:,} steps of the hybrid preset (best, median) | {cells} |{ratio}")
    print(f"\nload average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
