"""`drivesim eval`: a checkpoint's deterministic episodes; on drivesim envs with laps, lap times,
collisions and the results by condition (:mod:`drivesim.conditions`), optionally on the
generated held-out tracks (``--track-set``)."""

from __future__ import annotations

import json
import sys

from drivesim_cli import CLIError
from drivesim_cli.checks import check_env, checkpoint_env_id, make_env, register_envs, writable_file
from drivesim_cli.checks import seed as seed_type
from drivesim_cli.ray_support import add_ray_arguments, check_workers, session
from drivesim_cli.train import parse_env_kwargs, resolve_scenario

#: --track-set names: drivesim.evaluation's TEST_SEED_START and HELDOUT_SEED_START tracks
TRACK_SETS = ("test", "validation")


def add_eval_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a checkpoint deterministically")
    p.add_argument("--checkpoint", required=True, help="checkpoint.pt, its run directory, or 'pretrained' (the shipped driver)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--env", help="evaluate on this env id instead of the checkpoint's (spaces must match)")
    tracks = p.add_mutually_exclusive_group()
    tracks.add_argument("--track", metavar="NAME|FILE", help="drivesim envs: drive this track (built-in name, .toml file or random:SEED)")
    tracks.add_argument("--track-set", choices=TRACK_SETS,
                        help="drivesim envs: episode i drives the generated held-out track random:(S + i), S = 2,000,000 "
                             "for 'test' (used neither in training nor to pick best.pt) or 1,000,000 for 'validation' "
                             "(the tracks of train --heldout); every track is reset with --seed, so every driver meets "
                             "the same randomize= draws on it")
    p.add_argument("--env-kwargs", help="JSON object of keyword arguments for gymnasium.make (default: the checkpoint's), "
                                        "e.g. '{\"randomize\": \"full\"}'")
    p.add_argument("--seed", type=seed_type, default=None,
                   help="episode i is reset with seed + i (>= 0; default 1,000,000); with --track-set every track is "
                        "reset with seed (default 0, as the quickstart's and bench/'s lap trials)")
    p.add_argument("--json", help="also write the returns and their statistics to this JSON file")
    add_ray_arguments(p, workers_help="with --ray: episodes run as Ray tasks, at most N at a time (default: the cluster's CPUs)")
    p.set_defaults(func=run_eval)


def run_eval(args) -> int:
    register_envs()
    if args.seed is None:
        args.seed = 0 if args.track_set else 1_000_000
    if args.episodes <= 0:
        raise CLIError("--episodes must be positive")
    check_workers(args)
    with session(args.ray) as ray_session:  # with --ray: the episodes as Ray tasks
        return _run_eval(args, ray_session)


def _run_eval(args, ray_session) -> int:
    import numpy as np

    import agents
    from drivesim_cli.checkpoints import resolve_checkpoint

    if args.json:
        writable_file(args.json, "--json")
    checkpoint = resolve_checkpoint(args.checkpoint)
    try:
        policy = agents.load_policy(checkpoint)
    except agents.CheckpointError as err:
        raise CLIError(str(err)) from None
    env_kwargs = parse_env_kwargs(args.env_kwargs) if args.env_kwargs else None
    if args.env:
        args.env, env_kwargs = resolve_scenario(args.env, env_kwargs)
        check_env(args.env)
    env_id = args.env or checkpoint_env_id(policy.env_id, checkpoint)
    episodes = None
    from drivesim import is_drivesim_env

    if is_drivesim_env(env_id):
        from drivesim.registration import env_class

        if env_class(env_id).random_track and not (args.track or args.track_set):
            print(f"drivesim eval: {env_id} draws its tracks from its training seed range; --track-set test drives "
                  "held-out ones", file=sys.stderr)
        env_id, env_kwargs, episodes = _drive_episodes(policy, env_id, env_kwargs, args, ray_session)
        returns = np.array([ep.episode_return for ep in episodes])
    elif args.track or args.track_set:
        raise CLIError(f"--track and --track-set apply to drivesim envs only, not {env_id!r}")
    else:
        try:
            if ray_session is not None:
                returns = ray_session.evaluate(policy, args.episodes, args.seed, env_id, env_kwargs)
            else:
                returns = agents.evaluate(policy, episodes=args.episodes, seed=args.seed, env_id=env_id, env_kwargs=env_kwargs)
        except (agents.CheckpointError, agents.ConfigError) as err:
            raise CLIError(str(err)) from None
    print(f"{env_id}: {args.episodes} deterministic episodes, mean return {returns.mean():.2f} +/- {returns.std():.2f} (std)"
          f"  [min {returns.min():.2f}, max {returns.max():.2f}]")
    report = {"env_id": env_id, "checkpoint": str(args.checkpoint), "algo": policy.algo, "episodes": args.episodes,
              "seed": args.seed, "mean": float(returns.mean()), "std": float(returns.std()),
              "returns": [float(x) for x in returns]}
    if episodes is not None:
        laps = np.array([ep.laps for ep in episodes])
        clean = [ep for ep in episodes if ep.laps >= 1 and ep.collisions == 0]
        first_laps = [ep.lap_times[0] for ep in episodes if ep.lap_times]
        lap_text = f", mean first lap {np.mean(first_laps):.2f} s" if first_laps else ""
        print(f"laps per episode {laps.mean():.2f}; {len(clean)}/{len(episodes)} episodes lapped without a collision{lap_text}")
        from drivesim.conditions import breakdown, breakdown_table
        from drivesim.evaluation import nan_to_none

        rows = breakdown(episodes)
        print("\nby condition (a clean lap: at least one lap and no collision in the episode):\n" + breakdown_table(episodes, rows=rows))
        report.update(env_kwargs=env_kwargs, mean_laps=float(laps.mean()), clean_lap_rate=len(clean) / len(episodes),
                      breakdown=nan_to_none(rows), per_episode=[ep.to_dict() for ep in episodes])
    if args.json:
        from drivesim.atomic import atomic_write

        with atomic_write(args.json) as fh:
            fh.write(json.dumps(report, indent=2) + "\n")
    return 0


def _drive_episodes(policy, env_id: str, env_kwargs: dict | None, args, ray_session=None):
    """Deterministic drivesim episodes, one at a time, with laps, lap times, collisions and
    the conditions driven in; with --track-set, one generated held-out track each."""
    from drivesim import fixed_track_env, observation_settings
    from drivesim.evaluation import HELDOUT_SEED_START, TEST_SEED_START, drive, heldout_tracks

    # given settings replace the checkpoint's, but the readings it was trained with (observe_motion...) stay
    kwargs = dict(policy.env_kwargs) if env_kwargs is None else {**observation_settings(policy.env_kwargs), **env_kwargs}
    if args.track_set:
        start = TEST_SEED_START if args.track_set == "test" else HELDOUT_SEED_START
        tracks = heldout_tracks(args.episodes, start=start)
        jobs = [(*fixed_track_env(env_id, kwargs, t), args.seed) for t in tracks]
        env_id, kwargs = jobs[0][0], {k: v for k, v in jobs[0][1].items() if k != "track"}
    else:
        if args.track:
            env_id, kwargs = fixed_track_env(env_id, kwargs, args.track)
        jobs = [(env_id, kwargs, args.seed + i) for i in range(args.episodes)]
    env = make_env(*jobs[0][:2])
    try:
        _check_compatible(policy, env, env_id)
        if ray_session is not None and args.track_set:
            episodes = ray_session.drive_jobs(policy, jobs)
        elif ray_session is not None:
            episodes = ray_session.drive(policy, env_id, kwargs, [seed for _, _, seed in jobs])
        elif args.track_set:
            episodes = [_drive_one(policy, *job) for job in jobs]
        else:
            episodes = [drive(env, policy, seed=seed)[0] for _, _, seed in jobs]
    finally:
        env.close()
    return env_id, kwargs, episodes


def _drive_one(policy, env_id: str, kwargs: dict, seed: int):
    from drivesim.evaluation import drive

    env = make_env(env_id, kwargs)
    try:
        return drive(env, policy, seed=seed)[0]
    finally:
        env.close()


def _check_compatible(policy, env, env_id: str) -> None:
    import agents
    from drivesim.config import EnvConfig, readings_mismatch

    try:
        agents.check_compatible(policy, env, env_id)
    except agents.CheckpointError as err:
        raise CLIError(str(err)) from None
    config = getattr(env.unwrapped, "config", None)
    problem = readings_mismatch(policy.env_kwargs or {}, config) if isinstance(config, EnvConfig) else None
    if problem:  # e.g. --env-kwargs overriding a reading that keeps the observation's shape: it would drive blind
        raise CLIError(f"the checkpoint was {problem} (--env-kwargs must keep the readings it was trained with)")
