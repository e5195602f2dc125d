"""`drivesim train` and `drivesim resume` (`drivesim eval` is :mod:`drivesim_cli.evaluate`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drivesim_cli import CLIError
from drivesim_cli.checks import check_env, checkpoint_env_id, make_env, register_envs, writable_dir
from drivesim_cli.driving import add_heldout_randomize_argument, heldout_randomize
from drivesim_cli.imitate import add_imitation_arguments, check_imitation_arguments, imitation_state
from drivesim_cli.checks import seed as seed_type
from drivesim_cli.ray_support import add_ray_arguments, check_workers, session

TRAIN_WORKERS_HELP = "with --ray: the number of Ray env workers (actors), num_envs split between them (default: the cluster's CPUs)"


def resolve_scenario(env_id: str, env_kwargs: dict | None) -> tuple[str, dict | None]:
    """``scenario:NAME`` -> the scenario's Gymnasium id and settings (``--env-kwargs`` on top)."""
    if not env_id.startswith("scenario:"):
        return env_id, env_kwargs
    import scenarios

    try:
        gym_id, kwargs = scenarios.resolve_env(env_id.split(":", 1)[1])
    except scenarios.ScenarioError as err:
        raise CLIError(str(err)) from None
    return gym_id, {**kwargs, **(env_kwargs or {})}


def parse_env_kwargs(text: str | None) -> dict:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise CLIError(f"--env-kwargs is not valid JSON: {err}") from None
    if not isinstance(value, dict):
        raise CLIError("--env-kwargs must be a JSON object, e.g. '{\"friction\": 0.8}'")
    return value


def _budget(group: argparse.ArgumentParser) -> None:
    g = group.add_mutually_exclusive_group(required=True)
    g.add_argument("--steps", type=int, help="budget in environment steps")
    g.add_argument("--episodes", type=int, help="budget in finished episodes")


def add_train_parser(sub) -> None:
    from agents import ALGORITHMS

    p = sub.add_parser("train", help="train an agent on a Gymnasium env",
                       description="Train an agent. The config is the algorithm's defaults, overlaid by --config FILE "
                                   "(or, without it, the tuned preset for the env if one ships), then by --set KEY=VALUE.")
    p.add_argument("--env", required=True, help="Gymnasium id (CartPole-v1, MountainCarContinuous-v0, drivesim/RandomTrack-v0, ...) "
                                                "or scenario:NAME (see `drivesim scenarios`)")
    p.add_argument("--algo", required=True, help=f"one of {', '.join(ALGORITHMS)}")
    p.add_argument("--seed", type=seed_type, default=0)
    _budget(p)
    p.add_argument("--out", required=True, help="run directory (checkpoint.pt, episodes.csv, metrics.csv, tb/, config.toml)")
    p.add_argument("--overwrite", action="store_true",
                   help="train into a --out directory that is not empty, replacing the run in it")
    p.add_argument("--config", help="TOML file of config keys (flat key = value)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (repeatable); values are TOML: 0.1, true, [64, 64], \"gsde\"")
    p.add_argument("--num-envs", type=int, help="shorthand for --set num_envs=N")
    p.add_argument("--env-kwargs", help="JSON object of keyword arguments for gymnasium.make")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs (CSV only)")
    p.add_argument("--show-config", action="store_true", help="print the resolved config and exit")
    p.add_argument("--init-from", metavar="CHECKPOINT",
                   help="start from this checkpoint's networks, normalisation and optimiser state instead of fresh ones "
                        "(same algorithm and spaces; its config is the base that --config/--set change): a new run with "
                        "its own seed, budget and env settings, e.g. a randomised world after a plain one")
    p.add_argument("--heldout", type=int, default=0, metavar="N",
                   help="drivesim envs: every --eval-every steps, drive N held-out generated tracks (never trained on), "
                        "log lap completion to heldout.csv and TensorBoard, and keep the best checkpoint as best.pt")
    p.add_argument("--eval-every", type=int, default=50_000, metavar="STEPS", help="held-out evaluation period (default 50,000)")
    add_heldout_randomize_argument(p)
    add_imitation_arguments(p)
    add_ray_arguments(p, workers_help=TRAIN_WORKERS_HELP)
    p.set_defaults(func=run_train)


def run_train(args) -> int:
    import agents
    from agents.config import parse_overrides, to_dict
    from agents.defaults import resolve

    if args.algo not in agents.ALGORITHMS:
        raise CLIError(f"unknown algorithm {args.algo!r}; choose one of {', '.join(agents.ALGORITHMS)}")
    register_envs()
    args.env, scenario_kwargs = resolve_scenario(args.env, parse_env_kwargs(args.env_kwargs))
    check_env(args.env)
    try:
        overrides = parse_overrides(args.set)
        if args.num_envs is not None:
            overrides["num_envs"] = args.num_envs
        start = _initial_state(args, overrides) if args.init_from else None
        if start:
            cfg, source = start[1:]
            origins = dict.fromkeys(to_dict(cfg), source)
        else:
            cfg, source, origins = resolve(args.algo, args.env, args.config, overrides)
    except agents.ConfigError as err:
        raise CLIError(str(err)) from None
    if args.show_config:
        print(f"# {args.algo} on {args.env}: {source}")
        for k, v in to_dict(cfg).items():
            print(f"{k} = {v!r}  # {origins[k]}")
        return 0
    if (args.steps is not None and args.steps <= 0) or (args.episodes is not None and args.episodes <= 0):
        raise CLIError("the budget (--steps or --episodes) must be positive")
    check_imitation_arguments(args)
    check_workers(args, cap=cfg.num_envs, what="env workers")
    _check_out_dir(Path(args.out), args.overwrite)
    print(f"drivesim train: {args.algo} on {args.env}, seed {args.seed}, config from {source}", file=sys.stderr)
    env_kwargs = scenario_kwargs
    make_env(args.env, env_kwargs).close()  # bad settings are refused here, not in a worker mid-way
    if args.imitate:
        start = imitation_state(args, cfg, env_kwargs, start, _echo(args))
    with session(args.ray) as ray_session:
        make_collector = _ray_collector(ray_session, args, cfg.num_envs)
        evaluator = _heldout_evaluator(args, env_kwargs, ray_session)
        try:
            result = agents.train(args.env, args.algo, seed=args.seed, steps=args.steps, episodes=args.episodes, out_dir=args.out,
                                  config=cfg, env_kwargs=env_kwargs, progress=not args.no_progress,
                                  tensorboard=not args.no_tensorboard, callback=evaluator, callback_every=args.eval_every,
                                  make_collector=make_collector, resume_from=start[0] if start else None)
        except (agents.ConfigError, agents.CheckpointError) as err:
            raise CLIError(str(err)) from None
        finally:
            if evaluator is not None:
                evaluator.close()
    _summary(result)
    return 0


def _initial_state(args, overrides: dict):
    """--init-from: ``(RunState, config, source)`` of a fresh run (its seed, no steps done) that
    starts from the checkpoint's agent; the config is the checkpoint's, then --config, then --set."""
    import agents
    from agents.algorithms import make_agent
    from agents.checkpoint import space_from_spec
    from agents.config import load_toml, make_config, saved_config, to_dict
    from agents.train import RunState

    from drivesim_cli.checkpoints import resolve_checkpoint

    path = resolve_checkpoint(args.init_from)
    try:
        ckpt = agents.load_checkpoint(path)
    except agents.CheckpointError as err:
        raise CLIError(f"--init-from: {err}") from None
    if ckpt["algo"] != args.algo:
        raise CLIError(f"--init-from {args.init_from}: a checkpoint of {ckpt['algo']!r}, not of --algo {args.algo!r}")
    cfg = make_config(args.algo, {**to_dict(saved_config(args.algo, ckpt["config"])), **(load_toml(args.config) if args.config else {}),
                                  **overrides})
    obs_space, act_space = space_from_spec(ckpt["observation_space"]), space_from_spec(ckpt["action_space"])
    try:  # the networks the config makes must take the checkpoint's weights
        make_agent(args.algo, cfg, obs_space, act_space).load_state_dict(ckpt["agent"])
    except (RuntimeError, KeyError, ValueError) as err:
        raise CLIError(f"--init-from {args.init_from}: its weights do not fit this config: {str(err).splitlines()[0]}") from None
    state = RunState(seed=args.seed, agent=ckpt["agent"], env_id=ckpt["env_id"], observation_space=obs_space,
                     action_space=act_space)
    return state, cfg, f"checkpoint {path.name} (--init-from)" + (" + overrides" if overrides or args.config else "")


def _echo(args):
    """Print to stderr without breaking the progress bar."""
    from tqdm import tqdm

    return (lambda msg: tqdm.write(msg, file=sys.stderr)) if not args.no_progress else (lambda msg: print(msg, file=sys.stderr))


def _ray_collector(ray_session, args, num_envs: int, default_workers: int | None = None):
    """With --ray: the make_collector of agents.train (Ray env actors); else None (local)."""
    if ray_session is None:
        return None
    workers = ray_session.workers(args.workers if args.workers is not None else default_workers, cap=num_envs)
    print(f"drivesim {args.command}: collecting with {workers} Ray env worker(s) ({num_envs} envs) on {args.ray} "
          f"({ray_session.cpus} CPUs)", file=sys.stderr)
    return ray_session.collector(workers, _echo(args))


# what a training run writes in its directory (--overwrite removes the old run's copies)
RUN_FILES = ("checkpoint.pt", "best.pt", "episodes.csv", "metrics.csv", "heldout.csv", "config.toml", "tb", "imitation.csv",
             "imitation.pt")


def _check_out_dir(out: Path, overwrite: bool) -> None:
    """A new run goes into a new or empty directory: never silently over another run's
    checkpoint and logs, nor into a folder of unrelated files."""
    writable_dir(out, "--out")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if (out / "checkpoint.pt").exists() and not overwrite:
        raise CLIError(f"--out {str(out)!r} holds a training run (checkpoint.pt); continue it with "
                       f"`drivesim resume --out {out} --steps N`, or start over with --overwrite")
    others = sorted(p.name for p in out.iterdir() if p.name not in RUN_FILES)
    if others:
        raise CLIError(f"--out {str(out)!r} is not a run directory (it holds {', '.join(others[:5])}"
                       f"{' ...' if len(others) > 5 else ''}); choose a new or empty directory")
    if not overwrite:
        raise CLIError(f"--out {str(out)!r} holds the files of a training run; choose a new directory, or --overwrite")
    import shutil

    for name in RUN_FILES:  # the old run's files, so that the directory holds one run
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    print(f"drivesim train: --overwrite: removed the previous run in {out}", file=sys.stderr)


def _heldout_evaluator(args, env_kwargs: dict, ray_session=None, resume: bool = False):
    """The held-out lap evaluation callback for drivesim envs (None when not asked for);
    ``resume`` goes on with the run's heldout.csv and best score."""
    if args.heldout < 0 or args.eval_every <= 0:
        raise CLIError("--heldout must be >= 0 and --eval-every > 0")
    randomize = heldout_randomize(args.heldout_randomize)
    if not args.heldout:
        if randomize is not None:
            raise CLIError("--heldout-randomize needs --heldout N (the held-out tracks to drive)")
        return None
    from drivesim import is_drivesim_env

    from drivesim_cli.driving import HeldoutEvaluator

    if not is_drivesim_env(args.env):
        raise CLIError(f"--heldout applies to drivesim envs only, not {args.env!r}")
    from drivesim.evaluation import heldout_tracks

    try:
        return HeldoutEvaluator(args.out, heldout_tracks(args.heldout), env_kwargs, tensorboard=not args.no_tensorboard,
                                echo=_echo(args), env_id=args.env,
                                run_trials=ray_session.lap_trials if ray_session is not None else None, resume=resume,
                                randomize=randomize)
    except ValueError as err:  # a randomize the env refuses, or one a resumed heldout.csv was not written with
        raise CLIError(f"--heldout-randomize: {err}") from None


def _summary(result) -> None:
    import numpy as np

    last = result.episode_returns[-100:]
    mean = f"{np.mean(last):.2f}" if last else "n/a"
    print(f"trained {result.steps} steps, {result.episodes} episodes in {result.train_seconds:.1f} s; "
          f"mean return of the last {len(last)} episodes {mean}; checkpoint {result.checkpoint}")


def add_resume_parser(sub) -> None:
    p = sub.add_parser("resume", help="continue a training run from its checkpoint",
                       description="Continue a run from its checkpoint.pt. Edits to its config.toml are validated: "
                                   "those a resumed run can take (learning rates, clip range, epochs, ...) are applied "
                                   "and printed; any other change is refused, naming it.")
    p.add_argument("--out", required=True, help="the run directory given to `drivesim train --out`")
    _budget(p)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-tensorboard", action="store_true")
    add_ray_arguments(p, workers_help=TRAIN_WORKERS_HELP + "; default: the checkpoint's worker count")
    p.add_argument("--heldout", type=int, default=0, metavar="N",
                   help="drivesim envs: go on driving N held-out tracks every --eval-every steps, extending "
                        "heldout.csv and best.pt (give the N the run was trained with)")
    p.add_argument("--eval-every", type=int, default=50_000, metavar="STEPS", help="held-out evaluation period (default 50,000)")
    add_heldout_randomize_argument(p)
    p.set_defaults(func=run_resume)


def run_resume(args) -> int:
    import agents

    register_envs()
    checkpoint = Path(args.out) / "checkpoint.pt"
    if not checkpoint.is_file():
        raise CLIError(f"no checkpoint.pt in {args.out!r}")
    writable_dir(args.out, "--out")
    try:
        ckpt = agents.load_checkpoint(checkpoint)
        env_id = checkpoint_env_id(ckpt["env_id"], checkpoint)
        cfg, changes = agents.resumed_config(ckpt, Path(args.out) / "config.toml")
    except (agents.CheckpointError, agents.ConfigError) as err:
        raise CLIError(str(err)) from None
    for key, (old, new) in changes.items():
        print(f"drivesim resume: config.toml changes {key}: {old!r} -> {new!r}", file=sys.stderr)
    num_envs = int(cfg.num_envs)
    check_workers(args, cap=num_envs, what="env workers")
    recorded = ckpt.get("collector") or {"kind": "local", "workers": 1}
    ray_workers = recorded["workers"] if recorded.get("kind") == "ray" else None
    if ray_workers and args.ray is None:
        print(f"drivesim resume: this run collected with {ray_workers} Ray env workers; resuming locally "
              f"(give --ray ADDRESS to go on with Ray workers)", file=sys.stderr)
    args.env = env_id
    with session(args.ray) as ray_session:
        make_collector = _ray_collector(ray_session, args, num_envs, default_workers=ray_workers)
        evaluator = _heldout_evaluator(args, dict(ckpt["env_kwargs"]), ray_session, resume=True)
        if evaluator is None and (Path(args.out) / "heldout.csv").exists():
            print("drivesim resume: this run has heldout.csv; without --heldout N it is not extended and best.pt "
                  "is not updated", file=sys.stderr)
        try:
            result = agents.resume(args.out, steps=args.steps, episodes=args.episodes, progress=not args.no_progress,
                                   tensorboard=not args.no_tensorboard, env_id=env_id, make_collector=make_collector,
                                   config=cfg, callback=evaluator, callback_every=args.eval_every)
        except (agents.CheckpointError, agents.ConfigError) as err:
            raise CLIError(str(err)) from None
        finally:
            if evaluator is not None:
                evaluator.close()
    _summary(result)
    return 0
