"""Ray benchmark (issue 13): rollout collection with Ray env workers against the local
collector, in the same run, and the learner's share of the time.

    python bench/bench_ray.py [--env drivesim/RandomTrack-v0] [--num-envs 8] [--rollouts 3] [--cpus 2]

For each collector (the local `VectorEnvCollector`, then `RayCollector` with 1 and 2 env
workers on a local Ray instance of `--cpus` CPUs), the hybrid agent with the env's preset
collects `--rollouts` rollouts (after one untimed warm-up) and learns from each:

- collection throughput: env steps per wall second of `collect` (the learner's per-step
  `act` included, as in training);
- the learner's time: `act` (inside collect) and `learn` (the update), as a share of the
  wall time of collect + learn;
- per-step overhead: wall time of one collect step minus the envs' and act's share.

It also times `act` alone on batches of 8 and 512 observations and `learn` per sample,
the inputs of the on-paper cluster projection in bench/RESULTS.md. The ratio printed is
against the local collector of the same run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _agent(env_id: str, num_envs: int, observation_space, action_space):
    from agents.algorithms import make_agent
    from agents.config import resolve_config

    cfg, _ = resolve_config("hybrid", env_id, None, {"num_envs": num_envs})
    return make_agent("hybrid", cfg, observation_space, action_space), cfg


def measure(collector, env_id: str, num_envs: int, rollouts: int) -> dict[str, float]:
    agent, cfg = _agent(env_id, num_envs, collector.observation_space, collector.action_space)
    act_time = [0.0]

    def act(obs, start):
        t0 = time.perf_counter()
        out = agent.act(obs, start)
        act_time[0] += time.perf_counter() - t0
        return out

    rollout = collector.collect(act, cfg.n_steps)  # warm-up: workers started, caches filled
    agent.learn(rollout, 1.0)
    act_time[0] = 0.0
    t_collect = t_learn = 0.0
    for _ in range(rollouts):
        t0 = time.perf_counter()
        rollout = collector.collect(act, cfg.n_steps)
        t1 = time.perf_counter()
        agent.learn(rollout, 1.0)
        t_collect += t1 - t0
        t_learn += time.perf_counter() - t1
    steps = rollouts * cfg.n_steps * num_envs
    wall = t_collect + t_learn
    return {"steps": steps, "collect_s": t_collect, "act_s": act_time[0], "learn_s": t_learn,
            "collect_sps": steps / t_collect, "train_sps": steps / wall, "learner_share": (act_time[0] + t_learn) / wall,
            "step_ms": 1000 * t_collect / (rollouts * cfg.n_steps), "learn_us_per_sample": 1e6 * t_learn / steps}


def act_cost(env_id: str, observation_space, action_space, batch: int, repeat: int = 200) -> float:
    """Seconds per `act` call on `batch` observations."""
    agent, _ = _agent(env_id, batch, observation_space, action_space)
    obs = np.random.default_rng(0).normal(size=(batch, *observation_space.shape)).astype(np.float32)
    start = np.zeros(batch, bool)
    agent.act(obs, start)
    t0 = time.perf_counter()
    for _ in range(repeat):
        agent.act(obs, start)
    return (time.perf_counter() - t0) / repeat


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="drivesim/RandomTrack-v0")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rollouts", type=int, default=3)
    p.add_argument("--cpus", type=int, default=2)
    args = p.parse_args(argv)
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # a local instance, on loopback
    import torch

    import drivesim  # noqa: F401 - registers the ids
    from agents.rollout import VectorEnvCollector

    torch.set_num_threads(1)
    print(f"# bench_ray: {args.env}, hybrid preset, {args.num_envs} envs, {args.rollouts} timed rollouts per collector, "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    results = {}
    local = VectorEnvCollector(args.env, None, args.num_envs, seed=0)
    results["local"] = measure(local, args.env, args.num_envs, args.rollouts)
    spaces = (local.observation_space, local.action_space)
    local.close()

    import ray

    from agents.distributed import RayCollector

    ray.init(address="local", num_cpus=args.cpus, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    try:
        for workers in (1, 2):
            col = RayCollector(args.env, None, args.num_envs, seed=0, workers=workers, imports=("drivesim",))
            try:
                results[f"ray x{workers}"] = measure(col, args.env, args.num_envs, args.rollouts)
            finally:
                col.close()
    finally:
        ray.shutdown()
    base = results["local"]
    print(f"{'collector':<10} {'collect sps':>12} {'vs local':>9} {'train sps':>10} {'step ms':>8} {'act s':>7} "
          f"{'learn s':>8} {'learner share':>14}")
    for name, r in results.items():
        print(f"{name:<10} {r['collect_sps']:>12.0f} {r['collect_sps'] / base['collect_sps']:>8.2f}x {r['train_sps']:>10.0f} "
              f"{r['step_ms']:>8.2f} {r['act_s']:>7.2f} {r['learn_s']:>8.2f} {r['learner_share']:>13.0%}")
    for batch in (8, 512):
        print(f"act on {batch} observations: {1e3 * act_cost(args.env, *spaces, batch):.2f} ms per call")
    print(f"learn: {base['learn_us_per_sample']:.1f} us per sample (n_epochs of the preset)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
