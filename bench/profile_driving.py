"""Where training time goes (issue 12): the driving preset, profiled, against raw env stepping.

    python bench/profile_driving.py [--steps 100000] [--profile-steps 50000] [--raw-steps 20000] [--seed 0]
    python bench/profile_driving.py --ops --top 25 [--set JSON]    # torch.profiler's op table of one update

Trains the shipped preset (``hybrid`` on ``drivesim/RandomTrack-v0``, its rollout shape: 16
envs x 64 steps, 10 epochs of 1,024 since issue 12, 8 x 128 and 10 epochs of 256 before) in-process
through :func:`agents.train`, twice:

1. **timed**, with no profiler: a timer around the few entry points that split the loop
   (collector, vector-env step, drivesim step, reset, physics, rays, progress, policy call,
   update), each bucket exclusive of the ones it calls. These shares are the ones to act
   on: cProfile's per-call overhead inflates code made of many small Python calls (the
   simulator's, the vector env's) against code that is a few C calls (torch's);
2. **under cProfile**, for the function-level detail: the same buckets from cumulative
   times, and the top functions by cumulative and by self time.

Both count wall time (see `CLOCK`); the machine is shared, and the waits for a core dilate
every bucket alike. The raw-loop anchors report steps per wall second and per CPU second
(process time); the ratios are taken per CPU second.

In the same run it times the anchors: a bare ``Track-v0`` loop and a bare ``RandomTrack-v0``
loop (random actions, resets included, as ``bench/bench_sim.py``), Gymnasium's
``SyncVectorEnv`` of 8 ``RandomTrack-v0`` with random actions (the vector env without a
policy), the policy call at 8 and 64 envs, and one update on a fixed rollout at several
minibatch sizes. Every figure is printed with the load average beside it; the shares, not
the speeds, are what carries over to an idle machine.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import dataclasses
import functools
import io
import json
import os
import pstats
import sys
import time
from collections import defaultdict
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
import drivesim  # noqa: E402,F401  (registers the envs)
from agents.algorithms import make_agent  # noqa: E402
from agents.algorithms.base import Agent  # noqa: E402
from agents.algorithms.batched import BatchedAgent  # noqa: E402
from agents.config import make_config, resolve_config  # noqa: E402
from agents.rollout import VectorEnvCollector  # noqa: E402
from drivesim.car import Car  # noqa: E402
from drivesim._batch import BatchCore  # noqa: E402
from drivesim.batched import DriveVectorEnv  # noqa: E402
from drivesim.env import DriveEnv  # noqa: E402
from drivesim.progress import Progress  # noqa: E402
from drivesim.sensors import RaySensor  # noqa: E402

ENV = "drivesim/RandomTrack-v0"
ALGO = "hybrid"


def load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


# ----- the timed pass: perf_counter around the entry points -----------------------------
# (bucket, owner, method): the methods are wrapped on their classes for the run.
TIMED = [
    ("loop", sys.modules["agents.train"]._Run, "loop"),  # (`agents.train` is the function)
    ("collect", agents.rollout.VectorEnvCollector, "collect"),
    ("policy call", Agent, "act"),
    ("vector env step", gym.vector.SyncVectorEnv, "step"),
    ("batched env step", DriveVectorEnv, "step"),  # the presets' vector env (drivesim.batched)
    ("batched kernels", BatchCore, "step"),
    ("batched infos", BatchCore, "infos"),
    ("batched attach", BatchCore, "attach"),
    ("sim step", DriveEnv, "step"),
    ("sim reset", DriveEnv, "reset"),
    ("sim physics", Car, "substep"),
    ("sim rays", RaySensor, "cast_fractions"),
    ("sim progress", Progress, "project"),
    ("update", BatchedAgent, "learn"),
    ("update: batch prep", BatchedAgent, "_rollout_batch"),
    ("update: minibatch steps", BatchedAgent, "_minibatch_step"),
]


CLOCK = time.perf_counter
"""Wall time: a thread's CPU clock (time.thread_time) costs about 3 us a call here, against
0.4 us, and the simulator makes six timed calls per env step. On a loaded machine the
waits for a core fall at random, so they dilate every bucket alike: the shares hold."""


@contextlib.contextmanager
def timers():
    """Exclusive CPU time per bucket: each wrapped call's time minus its wrapped callees'
    (the rays cast in a reset count as rays, not as reset)."""
    exclusive: dict[str, float] = defaultdict(float)
    exclusive["timed calls"] = 0  # not a bucket: the count, for the timers' own cost
    stack: list[float] = []  # per open wrapped call: time spent in its wrapped callees
    saved = []
    for bucket, owner, name in TIMED:
        fn = owner.__dict__[name]
        saved.append((owner, name, fn))

        @functools.wraps(fn)  # keeps the signature (Gymnasium's env checker inspects reset's)
        def wrapped(*a, _fn=fn, _bucket=bucket, **kw):
            if not stack and _bucket != "loop":  # outside the training loop (the collector's first reset)
                return _fn(*a, **kw)
            stack.append(0.0)
            exclusive["timed calls"] += 1
            t = CLOCK()
            try:
                return _fn(*a, **kw)
            finally:
                elapsed = CLOCK() - t
                exclusive[_bucket] += elapsed - stack.pop()
                if stack:
                    stack[-1] += elapsed

        setattr(owner, name, wrapped)
    try:
        yield exclusive
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


LABELS = {
    "sim physics": "simulator: physics (Car.substep)",
    "sim rays": "simulator: rays (RaySensor.cast_fractions)",
    "sim progress": "simulator: progress (Progress.project)",
    "sim step": "simulator: rest of DriveEnv.step (obs, reward, info)",
    "sim reset": "simulator: reset (new track, world build)",
    "batched kernels": "simulator: the batched env's compiled step (BatchCore.step: physics, rays, progress of every car)",
    "batched attach": "simulator: the batched env taking a reset sub-env in (BatchCore.attach: packed geometry)",
    "batched infos": "vector env: the batched env's infos (BatchCore.infos)",
    "vector env step": "vector env + wrappers (SyncVectorEnv.step minus drivesim)",
    "batched env step": "vector env: rest of the batched env's step (actions, autoresets, copies)",
    "collect": "collector bookkeeping (buffers, final_obs, episodes)",
    "policy call": "policy call (normalise, torch forward, sample, numpy<->torch)",
    "update: batch prep": "update: batch prep (critic values, GAE, tensors)",
    "update: minibatch steps": "update: minibatch steps (forward, backward, Adam, clip)",
    "update": "update: rest (stats)",
}


def buckets(exclusive: dict[str, float], total: float) -> list[tuple[str, float]]:
    rows = [(label, exclusive.get(key, 0.0)) for key, label in LABELS.items()]
    return rows + [("train loop: logging, progress bar, other", total - sum(s for _, s in rows))]


def loop_seconds(exclusive: dict[str, float]) -> float:
    return sum(v for k, v in exclusive.items() if k != "timed calls")


def clock_cost() -> float:
    """Seconds per CLOCK() call, measured here and now."""
    n = 100_000
    t = time.perf_counter()
    for _ in range(n):
        CLOCK()
    return (time.perf_counter() - t) / n


def exclusive_from_cumulative(t: dict[str, float]) -> dict[str, float]:
    """cProfile's cumulative times made exclusive, as `timers` does (approximately: the
    rays and progress of a reset stay inside 'sim reset' and are subtracted from the step)."""
    return {"sim physics": t["sim physics"], "sim rays": t["sim rays"], "sim progress": t["sim progress"],
            "sim step": t["sim step"] - t["sim physics"] - t["sim rays"] - t["sim progress"],
            "sim reset": t["batched resets"] if t["batched env step"] else t["sim reset"],
            "batched kernels": t["batched kernels"], "batched attach": t["batched attach"], "batched infos": t["batched infos"],
            # one of the two vector envs runs: what it spends outside drivesim's own pieces
            "vector env step": t["vector env step"] - (t["sim step"] + t["sim reset"] if not t["batched env step"] else 0.0),
            "batched env step": t["batched env step"] - (t["sim step"] + t["batched resets"] + t["batched kernels"]
                                                         + t["batched attach"] + t["batched infos"] if t["batched env step"] else 0.0),
            "collect": t["collect"] - t["policy call"] - t["vector env step"] - t["batched env step"], "policy call": t["policy call"],
            "update: batch prep": t["update: batch prep"], "update: minibatch steps": t["update: minibatch steps"],
            "update": t["update"] - t["update: batch prep"] - t["update: minibatch steps"]}


def print_buckets(title: str, rows: list[tuple[str, float]], total: float, steps: int) -> None:
    print(f"\n{title}: {steps:,} steps in {total:.1f} s = {steps / total:,.0f} steps/s ({load()})")
    print("| bucket | seconds | share | us per env step |\n|---|---|---|---|")
    for name, sec in rows:
        print(f"| {name} | {sec:.2f} | {sec / total:.1%} | {sec / steps * 1e6:.1f} |")
    groups = {"simulator (step + reset)": [r for r in rows if r[0].startswith("simulator")],
              "vector env + collector": [r for r in rows if r[0].startswith(("vector", "collector"))],
              "policy call": [r for r in rows if r[0].startswith("policy")],
              "update loop": [r for r in rows if r[0].startswith("update")],
              "logging / other": [r for r in rows if r[0].startswith("train loop")]}
    print("\n| group | share |\n|---|---|")
    for g, rs in groups.items():
        print(f"| {g} | {sum(s for _, s in rs) / total:.1%} |")


def train_once(steps: int, seed: int):
    """The preset's training run; returns its result and the process CPU seconds it took."""
    cpu = time.process_time()
    result = agents.train(ENV, ALGO, seed=seed, steps=steps, progress=False, tensorboard=False)
    return result, time.process_time() - cpu


# ----- the cProfile pass ------------------------------------------------------------------
def _cum(stats: pstats.Stats, file_end: str, name: str) -> float:
    return sum(v[3] for (f, _, n), v in stats.stats.items() if n == name and f.replace(os.sep, "/").endswith(file_end))


def _cum_from(stats: pstats.Stats, file_end: str, name: str, caller_end: str, caller: str) -> float:
    """Cumulative time of `name` in calls from `caller` only (e.g. the resets inside a vector
    env's step, not the collector's first reset before the loop)."""
    return sum(ct for (f, _, n), v in stats.stats.items() if n == name and f.replace(os.sep, "/").endswith(file_end)
               for (cf, _, cn), (_, _, _, ct) in v[4].items() if cn == caller and cf.replace(os.sep, "/").endswith(caller_end))


def profile_pass(steps: int, seed: int, top: int) -> None:
    prof = cProfile.Profile()
    prof.enable()
    result, _ = train_once(steps, seed)
    prof.disable()
    st = pstats.Stats(prof)
    t = {"collect": _cum(st, "agents/rollout.py", "collect"), "policy call": _cum(st, "agents/algorithms/base.py", "act"),
         "vector env step": _cum(st, "gymnasium/vector/sync_vector_env.py", "step"),
         "batched env step": _cum(st, "drivesim/batched.py", "step"), "batched kernels": _cum(st, "drivesim/_batch.py", "step"),
         "batched infos": _cum(st, "drivesim/_batch.py", "infos"),
         # the batched env's autoresets (its first reset, before the loop, is not the loop's)
         "batched attach": _cum_from(st, "drivesim/_batch.py", "attach", "drivesim/batched.py", "step"),
         "batched resets": _cum_from(st, "drivesim/env.py", "reset", "drivesim/batched.py", "step"),
         "sim step": _cum(st, "drivesim/env.py", "step"), "sim reset": _cum(st, "drivesim/env.py", "reset"),
         "sim physics": _cum(st, "drivesim/car.py", "substep"), "sim rays": _cum(st, "drivesim/sensors.py", "cast_fractions"),
         "sim progress": _cum(st, "drivesim/progress.py", "project"), "update": _cum(st, "agents/algorithms/batched.py", "learn"),
         "update: batch prep": _cum(st, "agents/algorithms/batched.py", "_rollout_batch"),
         "update: minibatch steps": _cum(st, "agents/algorithms/batched.py", "_minibatch_step")}
    total = _cum(st, "agents/train.py", "loop")
    print_buckets("cProfile pass (wall time; shares biased towards many-small-call Python code)", buckets(exclusive_from_cumulative(t), total), total, result.steps)
    inner = {"backward": _cum(st, "torch/_tensor.py", "backward"), "Adam.step": _cum(st, "torch/optim/adam.py", "step"),
             "clip_grad_norm_": _cum(st, "torch/nn/utils/clip_grad.py", "clip_grad_norm_"),
             "actor.sample (policy call)": _cum(st, "agents/policies.py", "sample"),
             "obs normaliser (policy call)": _cum(st, "agents/normalize.py", "update") + _cum(st, "agents/normalize.py", "__call__")}
    print("\ninside the update and the policy call (cProfile cumulative):")
    for k, v in inner.items():
        print(f"  {k}: {v:.2f} s = {v / total:.1%}")
    for key in ("cumulative", "tottime"):
        out = io.StringIO()
        pstats.Stats(prof, stream=out).strip_dirs().sort_stats(key).print_stats(top)
        body = out.getvalue()
        print(f"\ntop {top} by {key} time:\n" + body[body.index("   ncalls"):].rstrip())


# ----- the anchors --------------------------------------------------------------------------
def rates(steps: int, wall: float, cpu: float) -> tuple[float, float]:
    return steps / wall, steps / cpu


def raw_env(env_id: str, steps: int, seed: int, **kwargs) -> tuple[float, float]:
    """(steps per wall second, per CPU second) of one env through gymnasium.make."""
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    out = rates(steps, time.perf_counter() - t, time.process_time() - c)
    env.close()
    return out


def raw_vector(num_envs: int, steps: int, seed: int) -> tuple[float, float]:
    envs = gym.make_vec(ENV, num_envs=num_envs, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    envs.action_space.seed(seed)
    envs.reset(seed=seed)
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps // num_envs):
        envs.step(envs.action_space.sample())
    out = rates(steps // num_envs * num_envs, time.perf_counter() - t, time.process_time() - c)
    envs.close()
    return out


def preset_config(**overrides):
    cfg, _ = resolve_config(ALGO, ENV)
    return make_config(ALGO, overrides, base=cfg) if overrides else cfg


def policy_call(num_envs: int, calls: int, seed: int) -> float:
    """Microseconds per env step of Agent.act on random observations, `num_envs` at a time."""
    space = gym.make(ENV).observation_space
    act_space = gym.make(ENV).action_space
    n_steps = preset_config().n_steps  # (a minibatch fits the smaller rollout: the call does not depend on it)
    agent = make_agent(ALGO, preset_config(num_envs=num_envs, batch_size=min(preset_config().batch_size, num_envs * n_steps)),
                       space, act_space)
    obs = np.random.default_rng(seed).uniform(0, 1, (num_envs, *space.shape)).astype(np.float32)
    start = np.zeros(num_envs, bool)
    t = time.process_time()
    for _ in range(calls):
        agent.act(obs, start)
    return (time.process_time() - t) / (calls * num_envs) * 1e6


def update_costs(batch_sizes: list[int], seed: int) -> None:
    """One update of the preset on the same collected rollout, per minibatch size."""
    cfg = preset_config()
    collector = VectorEnvCollector(ENV, {}, cfg.num_envs, seed)
    base = make_agent(ALGO, cfg, collector.observation_space, collector.action_space)
    rollout = collector.collect(base.act, cfg.n_steps)
    collector.close()
    samples = cfg.n_steps * cfg.num_envs
    print(f"\nOne update on a fixed rollout of {samples} samples, {cfg.n_epochs} epochs ({load()}):")
    print("| batch_size | gradient steps | ms per update | us per sample-epoch | ms per gradient step |\n|---|---|---|---|---|")
    for bs in batch_sizes:
        times = []
        for _ in range(3):
            agent = make_agent(ALGO, dataclasses.replace(cfg, batch_size=bs), collector.observation_space, collector.action_space)
            agent.load_state_dict(base.state_dict())
            t = time.process_time()
            agent.learn(rollout, 1.0)
            times.append(time.process_time() - t)
        best = min(times)
        grad_steps = cfg.n_epochs * -(-samples // bs)
        print(f"| {bs} | {grad_steps} | {best * 1e3:.0f} | {best / (samples * cfg.n_epochs) * 1e6:.2f} | "
              f"{best / grad_steps * 1e3:.2f} |  ({load()})")


def update_ops(seed: int, top: int, **overrides) -> None:
    """torch.profiler's table of one update of the preset on a fixed rollout: which ops a
    gradient step spends its time in (self CPU time, so every op counts once)."""
    from torch.profiler import ProfilerActivity, profile

    cfg = preset_config(**overrides)
    collector = VectorEnvCollector(ENV, {}, cfg.num_envs, seed, cfg.vectorization)
    agent = make_agent(ALGO, cfg, collector.observation_space, collector.action_space)
    rollouts = [collector.collect(agent.act, cfg.n_steps) for _ in range(2)]
    collector.close()
    agent.learn(rollouts[0], 1.0)  # warm: the optimiser's state exists, as in training
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        agent.learn(rollouts[1], 1.0)
    steps = cfg.n_epochs * -(-cfg.n_steps * cfg.num_envs // cfg.batch_size)
    print(f"\nOps of one update ({steps} gradient steps of {cfg.batch_size}; under the profiler, {load()}):")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=top))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=100_000, help="training steps of the timed pass")
    ap.add_argument("--profile-steps", type=int, default=50_000, help="training steps under cProfile (0: skip)")
    ap.add_argument("--raw-steps", type=int, default=20_000, help="steps of each raw env loop")
    ap.add_argument("--top", type=int, default=15, help="functions listed by cumulative and by self time")
    ap.add_argument("--batch-sizes", default="256,1024,2048", help="minibatch sizes of the update-cost table")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ops", action="store_true", help="only print torch.profiler's op table of one update, then stop")
    ap.add_argument("--set", type=json.loads, default={}, metavar="JSON",
                    help='with --ops: overrides of the preset, e.g. \'{"batch_size": 256}\'')
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(f"profile_driving: {ALGO} preset on {ENV}, seed {args.seed}, torch threads 1 ({load()})")
    if args.ops:
        update_ops(args.seed, args.top, **args.set)
        return 0

    anchors = {"raw Track-v0": raw_env("drivesim/Track-v0", args.raw_steps, args.seed),
               "raw RandomTrack-v0": raw_env(ENV, args.raw_steps, args.seed),
               "SyncVectorEnv x 8 RandomTrack-v0": raw_vector(8, args.raw_steps, args.seed)}
    for k, (wall, cpu) in anchors.items():
        print(f"{k} loop, random actions: {wall:,.0f} steps/s wall, {cpu:,.0f} steps per CPU-second ({load()})")

    wall = time.perf_counter()
    with timers() as t:
        result, cpu = train_once(args.steps, args.seed)
    wall = time.perf_counter() - wall
    total = loop_seconds(t)
    print_buckets("Timed pass (no profiler; wall time of the training loop)", buckets(t, total), total, result.steps)
    overhead = t["timed calls"] * 2 * clock_cost()
    print(f"\n{t['timed calls']:,} timed calls: the timers' clock reads cost about {overhead:.2f} s = {overhead / total:.1%} of the loop")
    train_sps = result.steps / cpu
    print(f"\ntraining: {result.steps / wall:,.0f} steps/s wall, {train_sps:,.0f} steps per CPU-second ({load()})")
    for k, (_, cpu_sps) in anchors.items():
        print(f"  training / {k}, per CPU-second: {train_sps / cpu_sps:.2f}x")

    for n in (8, 16, 64):
        print(f"policy call (Agent.act) at {n} envs: {policy_call(n, 2000 if n <= 16 else 300, args.seed):.1f} us per env step ({load()})")
    update_costs([int(b) for b in args.batch_sizes.split(",")], args.seed)
    if args.profile_steps > 0:
        profile_pass(args.profile_steps, args.seed, args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
