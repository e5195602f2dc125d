"""CartPole-v1: `hybrid` (its shipped preset) against Stable-Baselines3 PPO with the
rl-baselines3-zoo CartPole-v1 hyperparameters, in the same run, same evaluator.

Both train with one torch thread, after a warm-up run of each. Every --eval-every env
steps (the first rollout boundary at or after it) training pauses and the
current deterministic policy plays 100 evaluation episodes (agents.evaluate, seeds
1_000_000 + i); a run is solved at the first evaluation with mean >= 475. Wall time is
the training time up to that evaluation, evaluation time excluded, for both.

    python bench/bench_cartpole.py --seeds 5 --json bench/validate/benchmarks/cartpole.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
from agents.evaluate import evaluate  # noqa: E402
from sb3_policy import SB3Policy  # noqa: E402  (bench/ is the script's directory)

ENV = "CartPole-v1"
THRESHOLD = 475.0


def run_hybrid(seed: int, budget: int, eval_every: int, eval_episodes: int) -> dict:
    evals = []
    eval_time = [0.0]

    def cb(state):
        t = time.perf_counter()
        mean = float(evaluate(state.policy(), episodes=eval_episodes).mean())
        eval_time[0] += time.perf_counter() - t
        evals.append((state.steps, time.perf_counter() - t_start - eval_time[0], mean))
        return mean >= THRESHOLD

    t_start = time.perf_counter()
    agents.train(ENV, "hybrid", seed=seed, steps=budget, progress=False, tensorboard=False, callback=cb, callback_every=eval_every)
    return _summarise("hybrid", seed, evals)


def run_sb3(seed: int, budget: int, eval_every: int, eval_episodes: int) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    evals = []
    eval_time = [0.0]

    class EvalCallback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_eval = eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            self.next_eval += eval_every
            t = time.perf_counter()
            mean = float(evaluate(SB3Policy(self.model, ENV), episodes=eval_episodes).mean())
            eval_time[0] += time.perf_counter() - t
            evals.append((self.num_timesteps, time.perf_counter() - t_start - eval_time[0], mean))
            return mean < THRESHOLD

    def linear(v):
        return lambda progress_remaining: progress_remaining * v

    t_start = time.perf_counter()
    # rl-baselines3-zoo hyperparams/ppo.yml, CartPole-v1
    env = make_vec_env(ENV, n_envs=8, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20, ent_coef=0.0,
                learning_rate=linear(1e-3), clip_range=linear(0.2), seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=budget, callback=EvalCallback())
    return _summarise("sb3-ppo", seed, evals)


def _summarise(name, seed, evals):
    solved = next(((s, t, m) for s, t, m in evals if m >= THRESHOLD), None)
    best = max((m for _, _, m in evals), default=float("nan"))
    return {"agent": name, "seed": seed, "solved": solved is not None, "steps": solved[0] if solved else None,
            "seconds": round(solved[1], 2) if solved else None, "best_eval": best, "evals": evals}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--sb3-seeds", type=int, default=5)
    p.add_argument("--budget", type=int, default=100_000)
    p.add_argument("--eval-every", type=int, default=2048)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    torch.set_num_threads(1)
    # warm up both code paths (lazy imports, allocator) so the first timed run is not penalised
    run_hybrid(0, 2048, 10**9, 1)
    run_sb3(0, 2048, 10**9, 1)
    results = []
    for seed in range(max(args.seeds, args.sb3_seeds)):
        if seed < args.seeds:
            results.append(run_hybrid(seed, args.budget, args.eval_every, args.eval_episodes))
            print(_line(results[-1]), flush=True)
        if seed < args.sb3_seeds:
            results.append(run_sb3(seed, args.budget, args.eval_every, args.eval_episodes))
            print(_line(results[-1]), flush=True)
    print()
    print("| agent | seeds solved (eval mean >= 475 within %d steps) | median steps to solve | median wall s to solve |" % args.budget)
    print("|---|---|---|---|")
    med = {}
    for name in ("hybrid", "sb3-ppo"):
        rs = [r for r in results if r["agent"] == name]
        ok = [r for r in rs if r["solved"]]
        med[name] = statistics.median([r["seconds"] for r in ok]) if ok else float("nan")
        ms = statistics.median([r["steps"] for r in ok]) if ok else float("nan")
        print(f"| {name} | {len(ok)}/{len(rs)} | {ms:.0f} | {med[name]:.1f} |")
    ratio = med["sb3-ppo"] / med["hybrid"]
    print(f"\nwall-time ratio SB3 PPO / hybrid (medians over solved seeds): {ratio:.2f}  (> 1: hybrid is faster)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"results": results, "ratio_sb3_over_hybrid": ratio, "args": vars(args) | {"json": str(args.json)}}, indent=1))
    return 0


def _line(r):
    if r["solved"]:
        return f"{r['agent']:8s} seed {r['seed']}: solved at {r['steps']} steps, {r['seconds']:.1f} s"
    return f"{r['agent']:8s} seed {r['seed']}: not solved (best eval {r['best_eval']:.1f})"


if __name__ == "__main__":
    sys.exit(main())
