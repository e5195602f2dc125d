"""MountainCarContinuous-v0: `hybrid` (its shipped preset, 200 training episodes) against
Stable-Baselines3 PPO with the rl-baselines3-zoo MountainCarContinuous-v0 hyperparameters
(gSDE, VecNormalize, 20,000 steps), in the same run and with the same evaluator: the final
deterministic policy plays 100 episodes (seeds 1_000_000 + i); solved means mean >= 90.

    python bench/bench_mountaincar.py --seeds 5 --sb3-seeds 3 --json bench/validate/benchmarks/mountaincar.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
from agents.evaluate import evaluate  # noqa: E402

ENV = "MountainCarContinuous-v0"
THRESHOLD = 90.0


class _SB3Policy:
    def __init__(self, model, vecnorm):
        self.model, self.vecnorm = model, vecnorm
        self.env_id, self.env_kwargs = ENV, {}
        self.observation_space, self.action_space = model.observation_space, model.action_space

    def batch(self, obs):
        return self.model.predict(self.vecnorm.normalize_obs(obs), deterministic=True)[0]


def run_hybrid(seed: int, episodes: int, eval_episodes: int) -> dict:
    t0 = time.perf_counter()
    captured = {}
    r = agents.train(ENV, "hybrid", seed=seed, episodes=episodes, progress=False, tensorboard=False,
                     callback=lambda s: captured.__setitem__("p", s.policy()), callback_every=10**12)
    wall = time.perf_counter() - t0
    ret = evaluate(captured["p"], episodes=eval_episodes)
    return {"agent": "hybrid", "seed": seed, "eval_mean": float(ret.mean()), "eval_std": float(ret.std()), "steps": r.steps,
            "episodes": r.episodes, "train_seconds": round(wall, 1)}


def run_sb3(seed: int, steps: int, eval_episodes: int) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    t0 = time.perf_counter()
    # rl-baselines3-zoo hyperparams/ppo.yml, MountainCarContinuous-v0 (normalize: true)
    env = VecNormalize(make_vec_env(ENV, n_envs=1, seed=seed), gamma=0.9999)
    model = PPO("MlpPolicy", env, batch_size=256, n_steps=8, gamma=0.9999, learning_rate=7.77e-05, ent_coef=0.00429,
                clip_range=0.1, n_epochs=10, gae_lambda=0.9, max_grad_norm=5, vf_coef=0.19, use_sde=True,
                policy_kwargs=dict(log_std_init=-3.29, ortho_init=False), seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    n_episodes = len(model.ep_info_buffer) if model.ep_info_buffer is not None else None
    ret = evaluate(_SB3Policy(model, env), episodes=eval_episodes)
    return {"agent": "sb3-ppo", "seed": seed, "eval_mean": float(ret.mean()), "eval_std": float(ret.std()), "steps": steps,
            "episodes": n_episodes, "train_seconds": round(wall, 1)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--sb3-seeds", type=int, default=3)
    p.add_argument("--episodes", type=int, default=200, help="hybrid training budget in episodes")
    p.add_argument("--sb3-steps", type=int, default=20_000)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    torch.set_num_threads(1)
    results = []
    for seed in range(max(args.seeds, args.sb3_seeds)):
        if seed < args.seeds:
            results.append(run_hybrid(seed, args.episodes, args.eval_episodes))
            print(_line(results[-1]), flush=True)
        if seed < args.sb3_seeds:
            results.append(run_sb3(seed, args.sb3_steps, args.eval_episodes))
            print(_line(results[-1]), flush=True)
    print()
    print("| agent | budget | seeds solved (100-ep deterministic eval >= 90) | eval mean per seed | median train s |")
    print("|---|---|---|---|---|")
    for name, budget in (("hybrid", f"{args.episodes} episodes"), ("sb3-ppo", f"{args.sb3_steps} steps")):
        rs = [r for r in results if r["agent"] == name]
        ok = sum(r["eval_mean"] >= THRESHOLD for r in rs)
        evals = ", ".join(f"{r['eval_mean']:.1f}" for r in rs)
        print(f"| {name} | {budget} | {ok}/{len(rs)} | {evals} | "
              f"{np.median([r['train_seconds'] for r in rs]):.0f} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"results": results, "args": vars(args) | {"json": str(args.json)}}, indent=1))
    return 0


def _line(r):
    return (f"{r['agent']:8s} seed {r['seed']}: eval {r['eval_mean']:.1f} ± {r['eval_std']:.1f}"
            f" ({r['steps']} steps, {r['episodes']} episodes, {r['train_seconds']} s)")


if __name__ == "__main__":
    sys.exit(main())
