"""The robust driver's targets (issue 11): a hybrid checkpoint, and optionally SB3 PPO, against
the reference driver on 100 plain and 100 randomised held-out test tracks, by condition.

    .venv/bin/python bench/robust_driver.py --checkpoint pretrained --tracks 100 --workers 2 \
        [--sb3 runs/sb3/model.zip --sb3-vecnormalize runs/sb3/vecnormalize.pkl] [--json bench/results/robust.json]
    .venv/bin/python bench/robust_driver.py --train-sb3 1000000 --sb3-env-kwargs '{"randomize": "full"}' \
        --sb3-out runs/sb3 ...        # SB3 PPO trained first, bench_driving's settings, then judged alike

Every driver drives one lap trial per test track (generator seeds 2,000,000 and up, never
trained on nor used to pick a checkpoint), episode seed 0, so every driver meets the same
``randomize=`` draws on each track (:mod:`drivesim.randomize`). The plain world is
``--env-kwargs`` (default: the hybrid checkpoint's readings); the randomised world adds
``randomize=--randomize`` (default ``"full"``). The reference driver's trials are
``bench/randomized_reference.py``'s. ``--generator switchback`` judges on switchback circuits
(:mod:`drivesim.switchback`, hairpins in a row) instead of the star-shaped test tracks, and
``--track-set validation`` on the validation tracks. Printed per world: clean laps, mean lap
time, the mean of lap time / the reference's on the tracks both lapped, collisions; the targets (randomised
>= 95 % clean laps; plain 100 % at <= 1.0x the reference; hybrid >= SB3 on the randomised
world); and the randomised world by condition. ``--workers`` processes (the results do not
depend on it).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any


os.environ.setdefault("OMP_NUM_THREADS", "1")  # the worker processes are the parallelism
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from randomized_reference import parse_randomize, reference_trials  # noqa: E402

from drivesim.conditions import breakdown, breakdown_table  # noqa: E402
from drivesim.evaluation import (HELDOUT_SEED_START, TEST_SEED_START, heldout_tracks, nan_to_none,  # noqa: E402
                                 parallel_lap_trials, randomized_settings, relative_lap_times, summary)
from drivesim.tracks import GENERATORS  # noqa: E402


class CheckpointDriver:
    """A driver factory (picklable, for worker processes): the deterministic policy of an
    ``agents`` checkpoint (a file, a run directory or a shipped name such as ``pretrained``),
    checked against the env. Several, comma-separated, drive as one: the mean of their
    deterministic actions (``agents.MeanPolicy``, the ensemble ``drivesim train --imitate-teacher`` distils)."""

    def __init__(self, checkpoint: str):
        self.checkpoint = checkpoint
        self._members = None

    def paths(self) -> list[Path]:
        from drivesim_cli.checkpoints import resolve_checkpoint, split_checkpoints

        return [Path(resolve_checkpoint(name)) for name in split_checkpoints(self.checkpoint, "--checkpoint")]

    def __call__(self, env):
        import agents
        from drivesim_cli.checkpoints import split_checkpoints

        if self._members is None:
            import torch

            torch.set_num_threads(1)
            self._members = [agents.load_policy(path) for path in self.paths()]
            for policy in self._members:
                agents.check_compatible(policy, env, "drivesim/Track-v0")
        for name, policy in zip(split_checkpoints(self.checkpoint, "--checkpoint"), self._members):
            _check_readings(name, policy.env_kwargs, env)
        return agents.MeanPolicy.of(self._members)


def checkpoint_readings(path: Path) -> dict[str, Any]:
    """The observation settings a checkpoint was trained with (``drivesim.observation_settings``): the readings an
    env must give it; an ensemble's members share them (``CheckpointDriver`` checks)."""
    import agents
    from drivesim import observation_settings

    return observation_settings(agents.load_policy(path).env_kwargs)


def _check_readings(checkpoint: str, trained_with: dict[str, Any], env) -> None:
    """The env must give the checkpoint the readings it was trained on (drivesim.config.readings_mismatch)."""
    from drivesim.config import readings_mismatch

    problem = readings_mismatch(trained_with, env.unwrapped.config)
    if problem:
        raise ValueError(f"{checkpoint} was {problem}: give the checkpoint's readings in --env-kwargs")


class SB3Driver:
    """A driver factory (picklable) for a Stable-Baselines3 model zip, with the observation
    statistics of its ``VecNormalize`` (``VecNormalize.save``) when it was trained with one."""

    def __init__(self, model_zip: str, vecnormalize: str | None = None):
        self.model_zip, self.vecnormalize = model_zip, vecnormalize
        self._policy = None

    def __call__(self, env):
        if self._policy is None:
            import torch
            from stable_baselines3 import PPO
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            torch.set_num_threads(1)
            model = PPO.load(self.model_zip, device="cpu")
            if model.observation_space.shape != env.observation_space.shape:
                raise ValueError(f"{self.model_zip}: observations of shape {model.observation_space.shape}, the env's "
                                 f"are {env.observation_space.shape}")
            norm = None
            if self.vecnormalize:
                norm = VecNormalize.load(self.vecnormalize, DummyVecEnv([lambda: env]))
                norm.training = False
            self._policy = lambda obs: model.predict(obs if norm is None else norm.normalize_obs(obs), deterministic=True)[0]
        return self._policy


def train_sb3(steps: int, seed: int, env_kwargs: dict[str, Any], out: Path) -> SB3Driver:
    """SB3 PPO on RandomTrack-v0 with ``env_kwargs`` for ``steps`` env steps (bench_driving.py's
    settings: the presets' rollout and optimiser, VecNormalize); saved in ``out``."""
    import torch
    from bench_driving import sb3_ppo

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    model, venv = sb3_ppo(seed, env_kwargs)
    t = time.perf_counter()
    model.learn(total_timesteps=steps)
    print(f"SB3 PPO: {steps:,} steps in {time.perf_counter() - t:.0f} s on {env_kwargs}", flush=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    venv.close()
    return SB3Driver(str(out / "model.zip"), str(out / "vecnormalize.pkl"))


def judge(name: str, trials: list, reference: list) -> dict[str, Any]:
    """A driver's summary on one world, with its lap times relative to the reference's."""
    s = summary(trials)
    rel = relative_lap_times(trials, reference)
    return {"driver": name, **s, "lap_time_ratio": sum(rel) / len(rel) if rel else math.nan,
            "worst_lap_time_ratio": max(rel) if rel else math.nan, "tracks_both_lapped": len(rel)}


def print_world(title: str, rows: list[dict[str, Any]]) -> None:
    fmt = lambda v, spec: "-" if isinstance(v, float) and math.isnan(v) else format(v, spec)  # noqa: E731
    print(f"\n## {title}\n\n| driver | tracks | clean laps | mean lap time (s) | lap time / reference | worst | collisions |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['driver']} | {r['trials']} | {r['completion']:.0%} | {fmt(r['mean_lap_time'], '.2f')} | "
              f"{fmt(r['lap_time_ratio'], '.3f')} | {fmt(r['worst_lap_time_ratio'], '.3f')} | {r['collisions']} |")


def targets(results: dict[str, dict[str, Any]]) -> list[tuple[str, bool]]:
    """Issue 11's evaluation targets, each (what, met?)."""
    plain, rand = results["plain"]["drivers"], results["randomized"]["drivers"]
    out = [("randomised: hybrid >= 95% clean laps", rand["hybrid"]["completion"] >= 0.95),
           ("plain: hybrid 100% clean laps", plain["hybrid"]["completion"] == 1.0),
           ("plain: hybrid mean lap time <= 1.0x the reference's", plain["hybrid"]["lap_time_ratio"] <= 1.0)]
    if "sb3-ppo" in rand:
        out.append(("randomised: hybrid clean laps >= SB3 PPO's",
                    rand["hybrid"]["completion"] >= rand["sb3-ppo"]["completion"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="pretrained", help="the hybrid driver: checkpoint, run directory or a shipped name "
                                                                "('pretrained', 'pretrained-plain'); several, comma-separated, "
                                                                "drive as one: their mean action")
    ap.add_argument("--sb3", metavar="MODEL.zip", help="also judge this SB3 PPO model")
    ap.add_argument("--sb3-vecnormalize", metavar="FILE.pkl", help="the SB3 model's VecNormalize statistics")
    ap.add_argument("--train-sb3", type=int, metavar="STEPS", help="first train SB3 PPO for STEPS env steps, then judge it")
    ap.add_argument("--sb3-env-kwargs", default=None,
                    help="JSON: RandomTrack-v0 settings for --train-sb3 (default: --env-kwargs', the hybrid's readings)")
    ap.add_argument("--sb3-seed", type=int, default=0)
    ap.add_argument("--sb3-out", type=Path, default=Path("runs/sb3-robust"), help="where --train-sb3 saves the model")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--randomize", default="full", help="the randomised world: a preset name or a JSON table")
    ap.add_argument("--env-kwargs", default=None, help="JSON: settings of both worlds (default: the hybrid checkpoint's "
                                                        "readings, its observation settings; '{}': the env's defaults)")
    ap.add_argument("--generator", default="random", choices=GENERATORS,
                    help="which generator's test tracks: 'random' (star-shaped, the targets'), 'switchback' or 'fast'")
    ap.add_argument("--track-set", choices=("test", "validation"), default="test",
                    help="'test' (seeds 2,000,000 and up: the targets') or 'validation' (1,000,000 and up: to choose a "
                         "driver, e.g. among seeds, without looking at the test tracks)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.sb3 and args.train_sb3:
        ap.error("give --sb3 or --train-sb3, not both")
    import agents

    spec = parse_randomize(args.randomize)
    drivers: dict[str, Any] = {"hybrid": CheckpointDriver(args.checkpoint)}
    from drivesim_cli import CLIError

    try:  # a bad --checkpoint fails now, not after --train-sb3's hour
        paths = drivers["hybrid"].paths()
    except CLIError as err:
        ap.error(str(err))
    base = json.loads(args.env_kwargs) if args.env_kwargs is not None else checkpoint_readings(paths[0])
    if args.train_sb3:
        sb3_world = json.loads(args.sb3_env_kwargs) if args.sb3_env_kwargs is not None else base
        drivers["sb3-ppo"] = train_sb3(args.train_sb3, args.sb3_seed, sb3_world, args.sb3_out)
    elif args.sb3:
        drivers["sb3-ppo"] = SB3Driver(args.sb3, args.sb3_vecnormalize)
    first = TEST_SEED_START if args.track_set == "test" else HELDOUT_SEED_START
    tracks = heldout_tracks(args.tracks, first, args.generator)
    results: dict[str, Any] = {"command": " ".join(sys.argv), "tracks": [tracks[0], tracks[-1]]}
    for world, randomize in (("plain", "none"), ("randomized", spec)):
        t = time.perf_counter()
        reference = reference_trials(randomize, args.tracks, args.workers, base, args.generator, first)
        try:
            trials = {name: parallel_lap_trials(d, tracks, args.workers, **randomized_settings(base, randomize))
                      for name, d in drivers.items()}
        except (agents.CheckpointError, ValueError) as err:  # the world does not give a driver its readings
            ap.error(str(err))
        rows = [judge("reference driver", reference, reference)] + [judge(n, tr, reference) for n, tr in trials.items()]
        print_world(f"{world} ({args.tracks} {args.track_set} tracks, randomize={json.dumps(randomize)}; "
                    f"{time.perf_counter() - t:.0f} s)", rows)
        results[world] = {"randomize": randomize, "drivers": {r["driver"]: r for r in rows[1:]}, "reference": rows[0],
                          "breakdown": {n: breakdown(tr, reference) for n, tr in trials.items()},
                          "per_track": {n: [x.to_dict() for x in tr] for n, tr in {**trials, "reference": reference}.items()}}
        if world == "randomized":
            for name, tr in trials.items():
                print(f"\n### {name} by condition (against the reference driver on the same tracks)\n")
                print(breakdown_table(tr, reference, rows=results[world]["breakdown"][name]))
    results["targets"] = [{"target": what, "met": met} for what, met in targets(results)]
    print("\n## Targets\n")
    for what, met in targets(results):
        print(f"- [{'x' if met else ' '}] {what}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(nan_to_none(results), indent=2) + "\n")


if __name__ == "__main__":
    main()
