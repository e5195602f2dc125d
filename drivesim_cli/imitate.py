"""`drivesim train --imitate`: the DAgger phase before RL (agents.imitation), with the reference
driver, or the mean action of several checkpoints (--imitate-teacher), as the expert."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from drivesim_cli import CLIError
from drivesim_cli.checks import make_env


def _numbers(text: str, expected: str) -> tuple[float, ...]:
    """Comma-separated numbers, else an argparse error naming what was ``expected``."""
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None


def _at_least_zero(values: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) and v >= 0 for v in values)


def action_weights(text: str) -> tuple[float, ...]:
    """argparse type: comma-separated weights, each a number >= 0."""
    values = _numbers(text, "numbers separated by commas")
    if not _at_least_zero(values) or not any(v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"weights must be >= 0 and not all 0, got {text!r}")
    return values


def pace(text: str) -> tuple[float, float]:
    """argparse type: CORNER,BRAKE, two shares of the grip budget, each in (0, 1]."""
    values = _numbers(text, "CORNER,BRAKE as shares of the grip budget")
    if len(values) != 2 or not all(math.isfinite(v) and 0 < v <= 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected two shares of the grip budget in (0, 1] (CORNER,BRAKE), got {text!r}")
    return values


def hazard_weight(text: str) -> float:
    """argparse type: a weight > 0 (finite)."""
    values = _numbers(text, "a number")
    if len(values) != 1 or not (math.isfinite(values[0]) and values[0] > 0):
        raise argparse.ArgumentTypeError(f"expected one weight > 0, got {text!r}")
    return values[0]


def expert_share(text: str) -> float:
    """argparse type: a share in [0, 1]."""
    values = _numbers(text, "a share of the steps")
    if len(values) != 1 or not (math.isfinite(values[0]) and 0 <= values[0] <= 1):
        raise argparse.ArgumentTypeError(f"expected one share of the steps in [0, 1], got {text!r}")
    return values[0]


def margins(text: str) -> tuple[float, float]:
    """argparse type: BOX,CAR, two gaps in metres, each >= 0."""
    values = _numbers(text, "BOX,CAR in metres")
    if len(values) != 2 or not _at_least_zero(values):
        raise argparse.ArgumentTypeError(f"expected two gaps in metres >= 0 (BOX,CAR), got {text!r}")
    return values


#: the envs whose reference driver --imitate can follow (MultiCar's cars are not single envs)
IMITABLE = ("drivesim/Track-v0", "drivesim/RandomTrack-v0")


def imitation_state(args, cfg, env_kwargs: dict, start, echo):
    """--imitate: the RunState of a fresh run whose actor (and observation normaliser) DAgger
    fitted to the reference driver (or to --imitate-teacher's checkpoints), on the run's own envs and
    seed (from --init-from's agent if given); ``echo`` prints its progress."""
    import functools

    import gymnasium as gym
    import numpy as np
    import torch

    import drivesim
    from agents.algorithms import make_agent
    from agents.imitation import ImitationConfig, imitate
    from agents.rollout import make_vector_env
    from agents.train import RunState, seed_everything, usable_threads, write_run_checkpoint
    from drivesim.driver import HAZARD_KEY

    seed_everything(args.seed)
    torch.set_num_threads(usable_threads(cfg.torch_threads))  # the fit's floats depend on it, as training's do
    # the reference driver's margins, box and car sides, line past a box and pace in its labels (--imitate-margins,
    # --imitate-box-side, --imitate-pass-side, --imitate-pass-line, --imitate-car-braking, --imitate-box-line, --imitate-pace; by default as it drives)
    expert_kwargs = {} if args.imitate_margins is None else dict(zip(("obstacle_margin", "pass_gap"), args.imitate_margins))
    if args.imitate_pace:
        expert_kwargs.update(zip(("lat_accel", "brake_accel"), args.imitate_pace))
    if args.imitate_box_side:
        expert_kwargs["box_side"] = args.imitate_box_side
    if args.imitate_box_line:
        expert_kwargs["box_line"] = args.imitate_box_line
    if args.imitate_pass_side:
        expert_kwargs["pass_side"] = args.imitate_pass_side
    if args.imitate_pass_line:
        expert_kwargs["pass_line"] = args.imitate_pass_line
    if args.imitate_car_braking:
        expert_kwargs["car_braking"] = args.imitate_car_braking
    weigh = None
    heavy = args.imitate_hazard_weight

    def hazard_weights(flags) -> np.ndarray:  # --imitate-hazard-weight: W where a hazard shaped the label, else 1
        return np.where(np.asarray(flags, bool), heavy, 1.0)

    if args.imitate_teacher:  # students' mean action: needs no view of the env's state, any vectorization
        if heavy is not None and cfg.vectorization == "async":
            raise CLIError("--imitate-hazard-weight with --imitate-teacher needs the sub-envs in this process: "
                           "--set vectorization=sync or auto")
        expert = ensemble_teacher(args.imitate_teacher, args.env, env_kwargs)
        envs = make_vector_env(args.env, env_kwargs, cfg.num_envs, cfg.vectorization)
        if heavy is not None:  # the reference driver runs beside the teachers, only to say where the hazards are
            drivers = [drivesim.ReferenceDriver(getattr(e, "unwrapped", e)) for e in envs.envs]

            def weigh(obs, episode_start, info):
                _drive(drivers, episode_start)  # its actions are not used, only whether a hazard shaped them
                return hazard_weights([d.hazard for d in drivers])
    elif cfg.vectorization == "async":  # a process per sub-env, each labelling its own observations
        envs = gym.vector.AsyncVectorEnv([functools.partial(_labelled_env, args.env, env_kwargs, expert_kwargs)] * cfg.num_envs,
                                         autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        expert = None
        if heavy is not None:
            def weigh(obs, episode_start, info):
                return hazard_weights(info[HAZARD_KEY])
    else:
        envs = make_vector_env(args.env, env_kwargs, cfg.num_envs, cfg.vectorization)
        drivers = [drivesim.ReferenceDriver(getattr(e, "unwrapped", e), **expert_kwargs) for e in envs.envs]

        def expert(obs, episode_start):
            return np.stack(_drive(drivers, episode_start)).astype(np.float32)

        if heavy is not None:  # the hazards of the labels just given
            def weigh(obs, episode_start, info):
                return hazard_weights([d.hazard for d in drivers])

    def save(path: Path, rounds) -> RunState:
        """The student as it is now, after ``rounds``, written (atomically) to ``path``."""
        steps, seconds = sum(r.steps for r in rounds), sum(r.seconds for r in rounds)
        state = RunState(seed=args.seed, agent=agent.state_dict(), env_id=args.env, observation_space=obs_space,
                         action_space=act_space, train_seconds=seconds)
        write_run_checkpoint(path, args.algo, args.env, env_kwargs, cfg, agent,
                             {**state.counters(), "imitation_steps": steps},
                             {"imitation": "dagger", "imitation_teacher": args.imitate_teacher or "reference driver",
                              **({"imitation_margins": list(args.imitate_margins)} if args.imitate_margins else {}),
                              **({"imitation_box_side": args.imitate_box_side} if args.imitate_box_side else {}),
                              **({"imitation_pass_side": args.imitate_pass_side} if args.imitate_pass_side else {}),
                              **({"imitation_pass_line": args.imitate_pass_line} if args.imitate_pass_line else {}),
                              **({"imitation_car_braking": args.imitate_car_braking} if args.imitate_car_braking else {}),
                              **({"imitation_box_line": args.imitate_box_line} if args.imitate_box_line else {}),
                              **({"imitation_pace": list(args.imitate_pace)} if args.imitate_pace else {}),
                              **({"imitation_hazard_weight": heavy} if heavy is not None else {}),
                              **({"imitation_expert_floor": args.imitate_expert_floor} if args.imitate_expert_floor else {}),
                              **({"imitation_epochs": args.imitate_epochs} if args.imitate_epochs else {}),
                              **({"imitation_clip_aware": True} if args.imitate_clip_aware else {})},
                             with_critic=False)  # DAgger fits the actor only
        return state

    try:
        obs_space, act_space = envs.single_observation_space, envs.single_action_space
        agent = make_agent(args.algo, cfg, obs_space, act_space)
        if start is not None:
            agent.load_state_dict(start[0].agent)

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        log = (out / "imitation.csv").open("w")
        log.write("round,beta,steps,episodes,terminated,new_state_loss,fit_loss,seconds\n")

        done: list = []

        def report(r):
            done.append(r)
            log.write(f"{r.round},{r.beta:g},{r.steps},{r.episodes},{r.terminated:.4f},{r.new_state_loss:.6g},"
                      f"{r.fit_loss:.6g},{r.seconds:.2f}\n")
            log.flush()
            echo(f"imitation round {r.round + 1}/{args.imitate_rounds}: expert share {r.beta:.2f}, {r.steps:,} steps, "
                 f"{r.episodes} episodes ({r.terminated:.0%} crashed), loss on new states {r.new_state_loss:.4f}, "
                 f"after fit {r.fit_loss:.4f} ({r.seconds:.0f} s)")
            if args.imitate_keep_rounds:  # the student as this round left it (its budget: the rounds so far)
                save(out / f"imitation-round{r.round + 1}.pt", done)

        with log:
            rounds = imitate(agent, envs, expert, ImitationConfig(steps=args.imitate, rounds=args.imitate_rounds,
                                                                  action_weights=args.imitate_weights,
                                                                  clip_aware=args.imitate_clip_aware,
                                                                  beta_min=args.imitate_expert_floor or 0.0,
                                                                  epochs=args.imitate_epochs or ImitationConfig.epochs),
                             seed=args.seed, report=report, weigh=weigh)
    finally:
        envs.close()
    # the imitation's own driver, before RL touches it (drivesim eval --checkpoint RUN/imitation.pt)
    state = save(out / "imitation.pt", rounds)
    steps, seconds = sum(r.steps for r in rounds), sum(r.seconds for r in rounds)
    echo(f"imitation: {steps:,} labelled steps in {seconds:.0f} s (its driver: {out / 'imitation.pt'}); RL follows")
    return state, cfg, None


def _drive(drivers: list, episode_start) -> list:
    """Each sub-env's reference driver called once, reset first where an episode starts: their actions."""
    import numpy as np

    for i in np.flatnonzero(episode_start):
        drivers[i].reset()
    return [d() for d in drivers]


def ensemble_teacher(spec: str, env_id: str, env_kwargs: dict):
    """--imitate-teacher: ``expert(obs, episode_start)``, the mean deterministic action of the
    checkpoints in ``spec`` (comma-separated), each checked against the run's env."""
    import agents
    from drivesim.config import readings_mismatch
    from drivesim_cli.checkpoints import resolve_checkpoint, split_checkpoints

    env = make_env(env_id, env_kwargs)
    policies = []
    try:
        for name in split_checkpoints(spec, "--imitate-teacher"):
            try:
                policy = agents.load_policy(resolve_checkpoint(name))
                agents.check_compatible(policy, env, env_id)
            except (CLIError, agents.CheckpointError, OSError, ValueError) as err:
                raise CLIError(f"--imitate-teacher {name!r}: {str(err).split(': ', 1)[-1]}") from None
            problem = readings_mismatch(policy.env_kwargs or {}, env.unwrapped.config)
            if problem:
                raise CLIError(f"--imitate-teacher {name!r} was {problem}: the run's --env-kwargs must give its readings")
            policies.append(policy)
    finally:
        env.close()
    ensemble = agents.MeanPolicy.of(policies)
    return lambda obs, episode_start: ensemble.batch(obs)


def _labelled_env(env_id: str, env_kwargs: dict, expert_kwargs: dict):
    """A worker's env for --imitate with async vectorization: it gives the reference driver's
    action in info, as DAgger's label (drivesim.driver.ExpertLabels)."""
    from agents.rollout import make_env
    from drivesim.driver import ExpertLabels

    return ExpertLabels(make_env(env_id, env_kwargs), **expert_kwargs)
