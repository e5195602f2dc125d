"""Learning to drive: the hybrid agent (its shipped preset) against this project's PPO and
Stable-Baselines3 PPO on ``drivesim/RandomTrack-v0``, at the same budget of env steps, in
the same run, judged by the same held-out evaluation; the reference driver's lap time is
the yardstick.

Every ``--eval-every`` env steps training pauses and the current deterministic policy
drives one lap trial on each of ``--heldout`` generated tracks never trained on (generator
seeds from 1,000,000 up): success is a lap without touching a wall. A run reaches the
target at the first evaluation with at least ``--target`` completion; its wall time is the
training time up to then, evaluation excluded, for every learner alike. SB3 PPO uses the
rollout and optimiser settings of the ppo preset (and of the hybrid preset until issue 12
moved it to 16 envs x 64 steps, one minibatch of 1,024, lr 4e-4): 8 envs x 128 steps, 10
epochs of 256, lr 1e-4 linear, gamma 0.995, GAE 0.95, clip 0.2, initial action std e^-1,
with ``VecNormalize`` for the observations, since this project's agents normalise
observations too. One torch thread each (``collection = "overlapped"`` would collect in a
second process while learning: agents/pipeline.py; the presets collect and learn in turn).

Issue 12's targets: ``--within 60`` counts the runs that reach the target within 60 s of
training time, and every run's throughput (env steps per training second, evaluation
excluded, over the whole run) is compared with SB3 PPO's of the same seed, run next to it.
``--stop-at-target`` ends a run at its first evaluation at the target, ``--max-train-seconds``
once its training time passes that, and ``--sb3-steps`` gives SB3 its own budget (its
throughput needs no run to the target); the load average is recorded with every run.

    python bench/bench_driving.py --seeds 3 --steps 800000 --json bench/results/driving.json --plot bench/results/driving.png
    python bench/bench_driving.py --seeds 3 --steps 800000 --learners hybrid,sb3-ppo --stop-at-target \
        --max-train-seconds 150 --sb3-steps 150000 --within 60 --json bench/results/driving_fast.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
import drivesim  # noqa: E402
from drivesim.evaluation import heldout_tracks, lap_trials, relative_lap_times, summary  # noqa: E402

ENV = "drivesim/RandomTrack-v0"


def _record(evals: list, steps: int, train_s: float, trials, reference) -> dict:
    s = summary(trials)
    rel = relative_lap_times(trials, reference)
    row = {"steps": steps, "train_seconds": round(train_s, 2), "completion": s["completion"],
           "mean_lap_time": None if math.isnan(s["mean_lap_time"]) else round(s["mean_lap_time"], 3),
           "lap_time_ratio": round(float(np.mean(rel)), 4) if rel else None}
    evals.append(row)
    print(f"    {steps:>8,} steps {train_s:7.1f} s  completion {s['completion']:.0%}  "
          f"lap/ref {row['lap_time_ratio']}", flush=True)
    return row


@dataclass(frozen=True)
class Stop:
    """When a run ends before its step budget: at its first evaluation at the target
    (`at_target`), or once its training time passes `train_seconds`."""

    target: float
    at_target: bool = False
    train_seconds: float | None = None

    def __call__(self, completion: float, train_seconds: float) -> bool:
        return (self.at_target and completion >= self.target) or (self.train_seconds is not None and train_seconds >= self.train_seconds)


def _run_record(learner: str, seed: int, evals: list, steps: int, train_s: float, load: tuple, target: float) -> dict:
    return {"learner": learner, "seed": seed, "evals": evals, "steps": steps, "train_seconds": round(train_s, 2),
            "throughput": round(steps / train_s, 1), "load_average": [round(x, 2) for x in (*load, *os.getloadavg())],
            **_reached(evals, target)}


def run_ours(algo: str, seed: int, steps: int, every: int, tracks, reference, stop: Stop, overrides: dict | None = None) -> dict:
    evals: list = []
    load = os.getloadavg()

    def cb(state):
        pol = state.policy()
        row = _record(evals, state.steps, state.train_seconds, lap_trials(lambda env: pol, tracks), reference)
        return stop(row["completion"], state.train_seconds)

    r = agents.train(ENV, algo, seed=seed, steps=steps, progress=False, tensorboard=False, callback=cb, callback_every=every,
                     overrides=overrides)
    return _run_record(algo, seed, evals, r.steps, r.train_seconds, load, stop.target)


def sb3_ppo(seed: int, env_kwargs: dict | None = None, n_envs: int = 8):
    """SB3 PPO with the ppo preset's rollout and optimiser settings on ``n_envs`` VecNormalize'd
    ``RandomTrack-v0`` envs with ``env_kwargs`` (also used by bench/robust_driver.py): (model, venv)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env(ENV, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs), norm_obs=True, norm_reward=False)
    lin = lambda f: f * 1e-4  # noqa: E731  (SB3 passes the remaining fraction)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=10, learning_rate=lin, gamma=0.995,
                gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5,
                policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.Tanh, "log_std_init": -1.0}, seed=seed, verbose=0, device="cpu")
    return model, venv


def run_sb3(seed: int, steps: int, every: int, tracks, reference, stop: Stop) -> dict:
    from stable_baselines3.common.callbacks import BaseCallback

    model, venv = sb3_ppo(seed)
    evals: list = []
    load = os.getloadavg()

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_eval, self.train_s, self.t0, self.stop, self.steps = every, 0.0, time.perf_counter(), False, 0

        def _on_step(self) -> bool:
            return not self.stop

        def _on_rollout_end(self) -> None:  # SB3 calls it after collecting, before learning from the rollout
            self.train_s += time.perf_counter() - self.t0
            self.steps = self.num_timesteps
            if self.num_timesteps >= self.next_eval:
                self.next_eval += every
                obs_rms = venv.obs_rms

                def policy(obs):
                    norm = np.clip((obs - obs_rms.mean) / np.sqrt(obs_rms.var + venv.epsilon), -venv.clip_obs, venv.clip_obs)
                    return model.predict(norm.astype(np.float32), deterministic=True)[0]

                row = _record(evals, self.num_timesteps, self.train_s, lap_trials(lambda env: policy, tracks), reference)
                self.stop = stop(row["completion"], self.train_s)
            self.stop |= stop.train_seconds is not None and self.train_s >= stop.train_seconds
            self.t0 = time.perf_counter()

    callback = Evaluate()
    model.learn(total_timesteps=steps, callback=callback)
    venv.close()
    # the steps and time up to the last rollout's end: its update is not counted (in SB3's favour)
    return _run_record("sb3-ppo", seed, evals, callback.steps, callback.train_s, load, stop.target)


def _reached(evals: list, target: float) -> dict:
    for e in evals:
        if e["completion"] >= target:
            return {"reached": True, "steps_to_target": e["steps"], "seconds_to_target": e["train_seconds"],
                    "lap_time_ratio_at_target": e["lap_time_ratio"]}
    return {"reached": False, "steps_to_target": None, "seconds_to_target": None, "lap_time_ratio_at_target": None}


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def plot(runs: list, reference: dict, target: float, path: Path) -> None:
    """Held-out clean-lap completion against training wall time, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"hybrid": "tab:green", "ppo": "tab:blue", "sb3-ppo": "tab:orange"}
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    seen = set()
    for r in runs:
        xs = [e["train_seconds"] / 60 for e in r["evals"]]
        ys = [100 * e["completion"] for e in r["evals"]]
        label = r["learner"] if r["learner"] not in seen else None
        seen.add(r["learner"])
        ax.plot(xs, ys, "-o", ms=3, color=colours.get(r["learner"]), alpha=0.8, label=label)
    ax.axhline(100 * target, ls="--", color="grey", lw=1, label=f"target {target:.0%}")
    ax.set_xlabel("training wall time (minutes, evaluation excluded)")
    ax.set_ylabel("held-out clean laps (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"learning to drive on drivesim/RandomTrack-v0 (reference driver: {reference['mean_lap_time']:.1f} s laps)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed-start", type=int, default=0, help="first seed (to split the seeds over processes)")
    ap.add_argument("--steps", type=int, default=800_000, help="env-step budget of every learner")
    ap.add_argument("--eval-every", type=int, default=50_000)
    ap.add_argument("--heldout", type=int, default=20)
    ap.add_argument("--target", type=float, default=0.9, help="held-out clean-lap completion to reach")
    ap.add_argument("--learners", default="hybrid,ppo,sb3-ppo")
    ap.add_argument("--stop-at-target", action="store_true", help="end a run at its first evaluation at the target")
    ap.add_argument("--max-train-seconds", type=float, help="end a run once its training time passes this")
    ap.add_argument("--sb3-steps", type=int, help="SB3 PPO's env-step budget (default --steps)")
    ap.add_argument("--set", type=json.loads, default=None, metavar="JSON",
                    help="config overrides of this project's learners, e.g. '{\"collection\": \"sequential\"}'")
    ap.add_argument("--within", type=float, default=60.0, help="count the runs reaching the target within this many training seconds")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path, help="write the completion-against-wall-time curves here (PNG)")
    ap.add_argument("--replot", type=Path, metavar="JSON", help="only redraw --plot from a results file")
    args = ap.parse_args()
    if args.replot:
        data = json.loads(args.replot.read_text())
        plot(data["runs"], data["reference"], float(data["args"]["target"]), args.plot)
        return
    torch.set_num_threads(1)
    tracks = heldout_tracks(args.heldout)
    t = time.perf_counter()
    reference = lap_trials(lambda env: drivesim.ReferenceDriver(env), tracks)
    ref = summary(reference)
    print(f"reference driver: {ref['completion']:.0%} clean laps, mean lap {ref['mean_lap_time']:.2f} s "
          f"({time.perf_counter() - t:.1f} s)", flush=True)
    runs = []
    stop = Stop(args.target, args.stop_at_target, args.max_train_seconds)
    for seed in range(args.seed_start, args.seed_start + args.seeds):  # seed-major, so that the machine's load falls on every learner alike
        for learner in args.learners.split(","):
            print(f"{learner} seed {seed}", flush=True)
            if learner == "sb3-ppo":
                runs.append(run_sb3(seed, args.sb3_steps or args.steps, args.eval_every, tracks, reference, stop))
            else:
                runs.append(run_ours(learner, seed, args.steps, args.eval_every, tracks, reference, stop, args.set))
            print(f"    {runs[-1]['steps']:,} steps in {runs[-1]['train_seconds']} s of training: {runs[-1]['throughput']:,.0f} "
                  f"steps/s; load average {runs[-1]['load_average']}", flush=True)
            if args.json:  # partial results survive an interrupted benchmark
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                                 "reference": ref, "runs": runs}, indent=2))
    print(f"\n{'learner':8s} {'reached':>8s} {f'in {args.within:g} s':>8s} {'median steps':>13s} {'median s':>9s} "
          f"{'lap/ref':>8s} {'steps/s':>8s}")
    by = {}
    for r in runs:
        by.setdefault(r["learner"], []).append(r)
    for learner, rs in by.items():
        n = sum(r["reached"] for r in rs)
        fast = sum(r["reached"] and r["seconds_to_target"] <= args.within for r in rs)
        print(f"{learner:8s} {n:>5d}/{len(rs):<2d} {fast:>5d}/{len(rs):<2d} {_median([r['steps_to_target'] for r in rs]) or '-':>13} "
              f"{_median([r['seconds_to_target'] for r in rs]) or '-':>9} {_median([r['lap_time_ratio_at_target'] for r in rs]) or '-':>8} "
              f"{_median([r['throughput'] for r in rs]):>8,.0f}")
    for learner in by:
        if learner != "sb3-ppo" and "sb3-ppo" in by:  # per seed: the two ran next to each other, under the same load
            sb3 = {r["seed"]: r["throughput"] for r in by["sb3-ppo"]}
            ratios = [r["throughput"] / sb3[r["seed"]] for r in by[learner] if r["seed"] in sb3]
            print(f"{learner} / SB3 PPO throughput, per seed: {', '.join(f'{x:.2f}' for x in ratios)} (median {_median(ratios):.2f})")
    if args.plot:
        plot(runs, ref, args.target, args.plot)
    hyb, sb3 = _median([r["seconds_to_target"] for r in by.get("hybrid", [])]), _median([r["seconds_to_target"] for r in by.get("sb3-ppo", [])])
    if hyb and sb3:
        print(f"hybrid / SB3 PPO wall time to the target (medians): {hyb / sb3:.2f}")


if __name__ == "__main__":
    main()
