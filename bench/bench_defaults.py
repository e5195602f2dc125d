"""Defaults where no preset exists: `hybrid` with its defaults (presets switched off) against
Stable-Baselines3 PPO with *its* defaults, in the same run, on standard Gymnasium envs.

Per env: the budget of rl-baselines3-zoo's PPO table (hyperparams/ppo.yml, n_timesteps),
3 seeds, both agents. Scores per run: the mean training return of the last 10% of its
episodes, and a deterministic evaluation of the final policy (agents.evaluate, the same
evaluator for both, `--eval-episodes` episodes seeded 1,000,000 + i). The table gives the
mean ± std over seeds of each and the verdict (hybrid >= SB3 on the mean). SB3 PPO's
defaults: PPO("MlpPolicy", env) on one env (n_steps 2048, batch 64, 10 epochs, lr 3e-4
constant, gamma 0.99, GAE 0.95, clip 0.2, no normalisation). One torch thread per process;
`--jobs` runs that many in parallel (each run in its own process, so seeds do not interact).

The presets section reruns the shipped CartPole-v1 and MountainCarContinuous-v0 presets with
the protocols of bench_cartpole.py and bench_mountaincar.py, whose per-seed numbers are in
bench/RESULTS.md: a preset that still trains bit-identically reproduces them exactly.

    python bench/bench_defaults.py --json bench/results/defaults.json            # zoo budgets
    python bench/bench_defaults.py --quick                                        # 1 seed, 1/10 budgets
    python bench/bench_defaults.py --envs Pendulum-v1,MountainCar-v0 --budget MountainCar-v0=200000
    python bench/bench_defaults.py --agents hybrid --set exploration=gsde --json /tmp/screen.json   # a candidate default

`--set KEY=VALUE` (as `drivesim train --set`) changes the hybrid's defaults for a screen of a
candidate; the tables then say so, and its runs are kept apart from the defaults' in --json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sb3_policy import SB3Policy  # noqa: E402  (bench/ is the script's directory)
from agents.config import ConfigError, make_config, parse_overrides  # noqa: E402

ZOO_BUDGETS = {  # rl-baselines3-zoo hyperparams/ppo.yml, n_timesteps (LunarLander: its -v2 entries)
    "CartPole-v1": 100_000,
    "Pendulum-v1": 100_000,
    "MountainCarContinuous-v0": 20_000,
    "MountainCar-v0": 1_000_000,
    "LunarLander-v3": 1_000_000,
    "LunarLanderContinuous-v3": 1_000_000,
}
AGENTS = ("hybrid", "sb3-ppo")


def _scores(returns: list[float], eval_returns: np.ndarray) -> dict:
    n = max(1, len(returns) // 10)
    return {"last10": float(np.mean(returns[-n:])) if returns else float("nan"), "episodes": len(returns),
            "eval": float(eval_returns.mean()), "eval_std": float(eval_returns.std())}


def run_hybrid(env_id: str, seed: int, steps: int, eval_episodes: int, overrides: dict | None = None) -> dict:
    import agents
    from agents.config import resolve_config, to_dict
    from agents.evaluate import evaluate

    cfg, _ = resolve_config("hybrid", env_id, use_preset=False, overrides=overrides)
    captured = {}
    t0 = time.perf_counter()
    r = agents.train(env_id, "hybrid", seed=seed, steps=steps, config=cfg, progress=False, tensorboard=False,
                     callback=lambda s: captured.__setitem__("policy", s.policy()), callback_every=10**12)
    seconds = time.perf_counter() - t0
    out = _scores(r.episode_returns, evaluate(captured["policy"], episodes=eval_episodes))
    return out | {"train_seconds": round(seconds, 1), "config": to_dict(cfg)}



def run_sb3(env_id: str, seed: int, steps: int, eval_episodes: int) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    from agents.evaluate import evaluate

    returns: list[float] = []

    class Episodes(BaseCallback):
        def _on_step(self) -> bool:
            returns.extend(float(i["episode"]["r"]) for i in self.locals["infos"] if "episode" in i)
            return True

    t0 = time.perf_counter()
    model = PPO("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=seed), seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps, callback=Episodes())
    seconds = time.perf_counter() - t0
    return _scores(returns, evaluate(SB3Policy(model, env_id), episodes=eval_episodes)) | {"train_seconds": round(seconds, 1)}


def _job(job: tuple) -> dict:
    import torch

    torch.set_num_threads(1)
    agent, env_id, seed, steps, eval_episodes, overrides = job
    if agent == "hybrid":
        scores = run_hybrid(env_id, seed, steps, eval_episodes, overrides)
    else:
        scores = run_sb3(env_id, seed, steps, eval_episodes)
    return _run_of(job) | scores


def _run_of(job: tuple) -> dict:
    """What identifies a job's run in --json (its scores aside)."""
    agent, env_id, seed, steps, _, overrides = job
    return {"agent": agent, "env": env_id, "seed": seed, "steps": steps} | ({"overrides": overrides} if overrides else {})


def _preset_job(job: tuple) -> dict:
    """The presets' own benchmarks (bench_cartpole / bench_mountaincar), hybrid side, one seed."""
    import torch

    torch.set_num_threads(1)
    env_id, seed = job
    if env_id == "CartPole-v1":
        from bench.bench_cartpole import run_hybrid as cartpole
        r = cartpole(seed, 100_000, 2048, 100)
        return {"env": env_id, "seed": seed, "protocol": "steps to a 100-episode eval >= 475 (evals every 2,048 steps)",
                "value": r["steps"], "solved": r["solved"]}
    from bench.bench_mountaincar import run_hybrid as mountaincar
    r = mountaincar(seed, 200, 100)
    return {"env": env_id, "seed": seed, "protocol": "100-episode deterministic eval after 200 episodes",
            "value": round(r["eval_mean"], 1), "solved": r["eval_mean"] >= 90}


PRESET_RECORD = {  # bench/RESULTS.md, "Agents (issue 2)": seeds 0-4 of bench_cartpole / bench_mountaincar
    "CartPole-v1": [34816, 10240, 4096, 30720, 34816],
    "MountainCarContinuous-v0": [92.6, 92.3, 90.9, 92.3, 91.8],
}


def _ms(values: list[float]) -> str:
    if len(values) < 2:
        return f"{values[0]:.1f}" if values else "-"
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def _overrides_of(run: dict) -> dict:
    """The --set changes a hybrid run was screened with ({} for the defaults, and for SB3)."""
    return run.get("overrides") or {}


def _key(run: dict) -> tuple:
    return run["agent"], run["env"], run["seed"], run["steps"], json.dumps(_overrides_of(run), sort_keys=True)


def table(results: list[dict], envs: list[str], budgets: dict[str, int], overrides: dict | None = None) -> str:
    """The verdict per env: the hybrid's runs with these --set changes ({}: its defaults) against SB3's."""
    overrides = overrides or {}
    lines = [f"hybrid with --set {' '.join(f'{k}={v}' for k, v in overrides.items())}:"] if overrides else []
    lines += ["| env | steps | seeds | hybrid last-10% return | SB3 PPO last-10% return | hybrid eval | SB3 PPO eval | verdict (hybrid >= SB3, both scores) |",
              "|---|---|---|---|---|---|---|---|"]
    for env_id in envs:
        runs = [r for r in results if r["env"] == env_id and (r["agent"] != "hybrid" or _overrides_of(r) == overrides)]
        seeds = set.intersection(*({r["seed"] for r in runs if r["agent"] == a} for a in AGENTS))  # both agents ran them
        by = {a: sorted((r for r in runs if r["agent"] == a and r["seed"] in seeds), key=lambda r: r["seed"]) for a in AGENTS}
        if not seeds:
            continue
        mean = {(a, k): statistics.mean(r[k] for r in by[a]) for a in AGENTS for k in ("last10", "eval")}
        ok = all(mean["hybrid", k] >= mean["sb3-ppo", k] for k in ("last10", "eval"))
        diff = ", ".join(f"{k} {mean['hybrid', k] - mean['sb3-ppo', k]:+.1f}" for k in ("last10", "eval"))
        budget = f"{budgets[env_id]:,}" + ("" if budgets[env_id] == ZOO_BUDGETS.get(env_id) else f" (zoo: {ZOO_BUDGETS.get(env_id, 0):,})")
        lines.append(f"| {env_id} | {budget} | {len(by['hybrid'])} | {_ms([r['last10'] for r in by['hybrid']])} | "
                     f"{_ms([r['last10'] for r in by['sb3-ppo']])} | {_ms([r['eval'] for r in by['hybrid']])} | "
                     f"{_ms([r['eval'] for r in by['sb3-ppo']])} | {'**met**' if ok else '**not met**'} ({diff}) |")
    return "\n".join(lines)


def preset_table(results: list[dict]) -> str:
    lines = ["| preset | protocol | seed | now | recorded in RESULTS.md | same |", "|---|---|---|---|---|---|"]
    for r in results:
        recorded = PRESET_RECORD[r["env"]][r["seed"]] if r["seed"] < len(PRESET_RECORD[r["env"]]) else None
        lines.append(f"| hybrid-{r['env']} | {r['protocol']} | {r['seed']} | {r['value']} | {recorded} | "
                     f"{'yes' if r['value'] == recorded else 'NO'} |")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default=",".join(ZOO_BUDGETS), help="comma-separated env ids (default: all of the zoo table above)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--agents", default=",".join(AGENTS),
                   help="comma-separated agents to run (default: both); with --resume, the other agent's runs stay in --json, "
                        "so two processes can each run one agent on its own core and their files be merged")
    p.add_argument("--budget", action="append", default=[], metavar="ENV=STEPS", help="replace an env's zoo budget (say so when quoting)")
    p.add_argument("--quick", action="store_true", help="a smoke run: 1 seed, a tenth of every budget, 5 eval episodes, 1 preset seed")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--preset-seeds", type=int, default=3, help="seeds of the presets section (0 skips it)")
    p.add_argument("--jobs", type=int, default=2, help="runs in parallel, one process each")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="screen a candidate default: change the hybrid's defaults (a config key, as drivesim train --set); "
                        "its runs are kept apart from the defaults' in --json and in the table")
    p.add_argument("--json", type=Path)
    p.add_argument("--table", type=Path, metavar="JSON", help="print the tables of a (possibly partial) --json file and exit")
    p.add_argument("--resume", action="store_true",
                   help="keep the runs already in --json (same agent, env, seed and budget) and run only the missing ones: "
                        "a 1M-step SB3 run takes 20-30 min, and a run's scores do not depend on what ran beside it")
    args = p.parse_args()
    try:
        overrides = parse_overrides(args.set)
        make_config("hybrid", overrides)
    except ConfigError as e:
        p.error(f"--set: {e}")
    if args.table:
        data = json.loads(args.table.read_text())
        print(table(data["results"], list(data["budgets"]), data["budgets"], parse_overrides(data.get("args", {}).get("set"))))
        if data["presets"]:
            print("\n" + preset_table(sorted(data["presets"], key=lambda r: (r["env"], r["seed"]))))
        return 0
    envs = [e for e in args.envs.split(",") if e]
    budgets = {e: ZOO_BUDGETS.get(e, 100_000) for e in envs}
    for item in args.budget:
        env_id, _, steps = item.partition("=")
        budgets[env_id] = int(float(steps))
    if args.quick:
        args.seeds, args.eval_episodes, args.preset_seeds = 1, 5, min(args.preset_seeds, 1)
        budgets = {e: max(2048, b // 10) for e, b in budgets.items()}
    # seed by seed (a run cut short has the same seeds of every env, both agents), the presets last
    agents_run = [a for a in args.agents.split(",") if a]
    if unknown := set(agents_run) - set(AGENTS):
        p.error(f"--agents: unknown {sorted(unknown)}; choose from {', '.join(AGENTS)}")
    jobs = [(a, e, s, budgets[e], args.eval_episodes, overrides if a == "hybrid" else {})
            for s in range(args.seeds) for e in envs for a in agents_run]
    preset_jobs = [(e, s) for e in PRESET_RECORD for s in range(args.preset_seeds)]
    results, presets, other_runs, other_budgets = [], [], [], {}
    if args.resume:
        if not (args.json and args.json.exists()):
            p.error("--resume needs an existing --json file")
        done = json.loads(args.json.read_text())
        other_budgets = {e: b for e, b in done.get("budgets", {}).items() if e not in budgets}
        wanted = {_key(_run_of(j)) for j in jobs}
        results = [r for r in done["results"] if _key(r) in wanted]
        other_runs = [r for r in done["results"] if _key(r) not in wanted]  # other envs' (and other screens') runs stay in the file
        presets = list(done["presets"])  # every preset run stays in the file, as the other envs' runs do
        kept = {_key(r) for r in results}
        jobs = [j for j in jobs if _key(_run_of(j)) not in kept]
        preset_jobs = [j for j in preset_jobs if j not in {(r["env"], r["seed"]) for r in presets}]
        print(f"--resume: {len(results)} runs and {len(presets)} preset runs kept from {args.json}, {len(jobs)} + {len(preset_jobs)} to run", flush=True)

    def save():
        if args.json:  # after every run, so that an interrupted benchmark keeps what it measured
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"results": results + other_runs, "presets": presets, "budgets": budgets | other_budgets,
                                             "args": vars(args) | {"json": str(args.json)}}, indent=1))

    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        for r in pool.imap_unordered(_job, jobs):
            results.append(r)
            save()
            print(f"{r['env']:26s} {r['agent']:8s} seed {r['seed']}: last-10% {r['last10']:8.1f}  eval {r['eval']:8.1f}"
                  f"  ({r['episodes']} episodes, {r['train_seconds']} s)", flush=True)
        for r in pool.imap_unordered(_preset_job, preset_jobs):
            presets.append(r)
            save()
            print(f"preset hybrid-{r['env']} seed {r['seed']}: {r['value']}", flush=True)
    presets.sort(key=lambda r: (r["env"], r["seed"]))
    print(f"\n({time.perf_counter() - t0:.0f} s wall, {args.jobs} jobs)\n")
    print(table(results + other_runs, envs, budgets, overrides))
    if presets:
        print()
        print(preset_table(presets))
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
