"""Batched env benchmark (issue 12): drivesim's batched env against Gymnasium's SyncVectorEnv.

    python bench/bench_batched.py [--num-envs 64] [--steps 300] [--repeat 5] [--track oval]

Measures, in the same run and on one core (numba, OpenMP and torch threads = 1):

1. ``gymnasium.make_vec("drivesim/Track-v0", num_envs=N, vectorization_mode="vector_entry_point")``
   (``drivesim.batched``): aggregate env steps per wall second;
2. the anchor: ``gymnasium.vector.SyncVectorEnv`` over N ``gymnasium.make("drivesim/Track-v0")``
   copies (same-step autoreset, as the trainer uses it), the same actions; and the ratio;
3. the same two on ``drivesim/RandomTrack-v0``, where every reset generates a new track
   (resets weigh more there; their cost alone: bench/bench_resets.py), and the batched env at N = 1 against a lone env;
4. in every round, a lone ``gymnasium.make`` env too: a gauge of how fast the shared core was
   then (the batched env's rate over the lone env's, in the same round).

Actions are random, mostly forward (steering uniform in [-0.3, 0.3], throttle |U(-1, 1)|): the
cars drive, crash now and then and are reset (autoresets included in the time). The two envs
alternate over ``--repeat`` rounds (the machine is shared: ABAB); each figure is the best
round, the median is printed beside it. The load average is printed at the start and the end.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import drivesim  # noqa: E402,F401


def actions(n: int, steps: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.0, 1.0, (steps, n, 2)).astype(np.float32)
    a[..., 0] *= 0.3
    a[..., 1] = np.abs(a[..., 1])
    return a


def make(kind: str, env_id: str, n: int, **kw) -> gym.vector.VectorEnv:
    if kind == "batched":
        return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    return gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kw) for _ in range(n)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def rate(envs: gym.vector.VectorEnv, acts: np.ndarray, seed: int) -> float:
    """Aggregate env steps per wall second over ``acts`` (steps, n, 2), autoresets included."""
    envs.reset(seed=seed)
    for a in acts[:10]:  # warm-up (numba's first calls, caches)
        envs.step(a)
    t = time.perf_counter()
    for a in acts:
        envs.step(a)
    return acts.shape[0] * acts.shape[1] / (time.perf_counter() - t)


def lone_rate(env_id: str, acts: np.ndarray, seed: int, **kw) -> float:
    env = gym.make(env_id, **kw)
    env.reset(seed=seed)
    t = time.perf_counter()
    for a in acts[:, 0]:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return acts.shape[0] / (time.perf_counter() - t)


def compare(env_id: str, n: int, steps: int, repeat: int, **kw) -> None:
    """Batched, SyncVectorEnv and (a speed gauge of the moment) one lone env, round after round."""
    acts = actions(n, steps)
    batched, sync = make("batched", env_id, n, **kw), make("sync", env_id, n, **kw)
    got = {"batched": [], "sync": [], "lone": []}
    for r in range(repeat):
        got["batched"].append(rate(batched, acts, seed=r))
        got["sync"].append(rate(sync, acts, seed=r))
        got["lone"].append(lone_rate(env_id, actions(1, 10 * steps, seed=r), r, **kw))
    b, s = max(got["batched"]), max(got["sync"])
    med = {k: statistics.median(v) for k, v in got.items()}
    gauge = max(b / lone for b, lone in zip(got["batched"], got["lone"]))
    print(f"{env_id} {kw or ''} N={n}: batched {b:,.0f} steps/s (median {med['batched']:,.0f}); "
          f"SyncVectorEnv {s:,.0f} (median {med['sync']:,.0f}); ratio {b / s:.2f}x (medians "
          f"{med['batched'] / med['sync']:.2f}x); a lone env {max(got['lone']):,.0f} (median {med['lone']:,.0f}), "
          f"the batched env at most {gauge:.2f}x a lone env of the same round")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--track", default="oval")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    compare("drivesim/Track-v0", args.num_envs, args.steps, args.repeat, track=args.track)
    compare("drivesim/RandomTrack-v0", args.num_envs, args.steps, args.repeat)
    acts = actions(1, 20 * args.steps)
    one = [rate(make("batched", "drivesim/Track-v0", 1, track=args.track), acts, seed=r) for r in range(args.repeat)]
    lone = [lone_rate("drivesim/Track-v0", acts, r, track=args.track) for r in range(args.repeat)]
    print(f"drivesim/Track-v0 N=1: batched {max(one):,.0f} steps/s, a lone gymnasium.make env {max(lone):,.0f} "
          f"(ratio {max(one) / max(lone):.2f}x)")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
