"""`drivesim train --imitate`: the DAgger phase before RL (agents.imitation), with the reference
driver, or the mean action of several checkpoints (--imitate-teacher), as the expert."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from drivesim.driver import BOX_LINES, BOX_SIDES, CAR_BRAKINGS, LEFT_BIAS, PASS_LINES, PASS_SIDES, SIDE_CHOICE_DISTANCE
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

#: the flags that shape the reference driver's labels (--imitate-NAME, recorded as imitation_NAME, in this
#: order) and the ReferenceDriver keywords each sets; --imitate-teacher's labels take none of them
LABEL_SHAPING = {
    "margins": ("obstacle_margin", "pass_gap"),
    "box_side": ("box_side",),
    "pass_side": ("pass_side",),
    "pass_line": ("pass_line",),
    "car_braking": ("car_braking",),
    "box_line": ("box_line",),
    "pace": ("lat_accel", "brake_accel"),
}
#: the fit's own flags (--imitate-NAME), recorded after the label-shaping ones where given
FIT_OPTIONS = ("hazard_weight", "expert_floor", "epochs", "clip_aware")
#: every --imitate-* flag that means nothing without --imitate (--imitate-rounds has a default)
NEEDS_IMITATE = ("weights", "clip_aware", "teacher", *LABEL_SHAPING, "hazard_weight", "expert_floor",
                 "keep_rounds", "epochs")


def add_imitation_arguments(p: argparse.ArgumentParser) -> None:
    """`drivesim train`'s --imitate and its --imitate-* flags."""
    p.add_argument("--imitate", type=int, default=0, metavar="STEPS",
                   help="drivesim envs: before RL, fit the actor to the reference driver by DAgger (agents/imitation.py) "
                        "over STEPS labelled env steps, the reference driver reading the true track, grip and traffic "
                        "as the policy cannot; the run's log is imitation.csv. Pair it with --set critic_warmup=N. "
                        "With --set vectorization=async each sub-env runs, and is labelled, in its own process")
    p.add_argument("--imitate-rounds", type=int, default=10, metavar="N", help="DAgger rounds of --imitate (default 10)")
    p.add_argument("--imitate-epochs", type=int, default=None, metavar="N",
                   help="passes of --imitate's fit over the aggregated data after each round (default 4)")
    p.add_argument("--imitate-weights", type=action_weights, default=None, metavar="STEER,THROTTLE",
                   help="weights of the steering and throttle errors in --imitate's fit (default 1,1)")
    p.add_argument("--imitate-clip-aware", action="store_true",
                   help="--imitate fits the action the env executes: a label at a bound (full throttle, full brake, "
                        "full lock) is met by any action at or beyond it, as the env clips it (default: plain squared "
                        "error, which pulls a student's mean in from the bound)")
    p.add_argument("--imitate-teacher", default=None, metavar="CKPT[,CKPT...]",
                   help="--imitate's labels are the mean deterministic action of these checkpoints (on the run's own "
                        "observations, which must be theirs) instead of the reference driver's: several students "
                        "distilled into one network")
    p.add_argument("--imitate-margins", type=margins, default=None, metavar="BOX,CAR",
                   help="the reference driver's labels keep these gaps, metres, from a box it steers round and a car "
                        "it passes (default 1.5,1.6, as it drives): wider, for a student that cuts them closer")
    p.add_argument("--imitate-pace", type=pace, default=None, metavar="CORNER,BRAKE",
                   help="the reference driver's labels use these shares of the grip budget in corners and when braking "
                        "for one (default 0.75,0.55, as it drives and as lap times are judged): higher, for a student "
                        "that laps slower than its labels; bench/RESULTS.md, \"A faster pace in the labels\", measures it")
    p.add_argument("--imitate-hazard-weight", type=hazard_weight, default=None, metavar="W",
                   help="in --imitate's fit, a state where a box or a car shapes the reference driver's action (it "
                        "steers round a box, follows, passes or moves back after passing a car) weighs W times a "
                        "plain one (default 1: all alike); with --imitate-teacher the reference runs beside the "
                        "teachers only to say where those states are")
    p.add_argument("--imitate-expert-floor", type=expert_share, default=None, metavar="F",
                   help="the expert (the reference driver or --imitate-teacher) drives at least this share of every "
                        "DAgger round's steps (default 0: its share halves each round, 1, 0.5, 0.25, ...), so that the "
                        "states it drives into stay in the data however many rounds the student drives itself")
    p.add_argument("--imitate-box-side", choices=BOX_SIDES, default=None,
                   help="where a box has room on both sides, the reference driver's labels pass it on the side with "
                        f"more room (room, as it drives) or on the side of its centre the car is on "
                        f"{SIDE_CHOICE_DISTANCE:g} m before it (keep): the side of a label a student reads from its own "
                        "place, not from the box's; bench/RESULTS.md, \"Which side of a box\", measures what it gains")
    p.add_argument("--imitate-box-line", choices=BOX_LINES, default=None,
                   help="beside a box in its way, the reference driver's labels move the path to the middle of the "
                        "gap between the box and the wall (gap, as it drives) or just the margin from the box (margin): "
                        "a path that moves as far as the box comes in, not metres for a box a few cm nearer")
    p.add_argument("--imitate-pass-side", choices=PASS_SIDES, default=None,
                   help="where a car ahead can be passed on either side, the reference driver's labels pass it on "
                        f"the side nearer the car's own place (near, as it drives) or on the left unless the right is "
                        f"{LEFT_BIAS:g} m nearer (left): a side that does not flip with a few cm of the car's offset")
    p.add_argument("--imitate-pass-line", choices=PASS_LINES, default=None,
                   help="beside a car they pass, the reference driver's labels keep the line and side chosen when "
                        "the pass began (fixed, as it drives), choose them afresh at every step from where the car "
                        "is now (tracking), or decide the whole pass from the present state, for cars in sight only "
                        "(memoryless): labels that are a function of what the student sees, not of the past")
    p.add_argument("--imitate-car-braking", choices=CAR_BRAKINGS, default=None,
                   help="behind a car they follow, the reference driver's labels brake as hard as the IDM asks (idm, "
                        "as it drives) or no harder than for a corner (held: the --imitate-pace brake share of the "
                        "grip), as full braking in a bend spins the car")
    p.add_argument("--imitate-keep-rounds", action="store_true",
                   help="also write each DAgger round's student as imitation-round<K>.pt: rounds 1-K of a run are "
                        "those of a K-round run of the same steps per round, so one run gives the whole budget curve")


def _given(args, name: str) -> bool:
    value = getattr(args, f"imitate_{name}")
    return value is not None and value is not False  # 0.0 (--imitate-expert-floor 0) is given


def check_imitation_arguments(args) -> None:
    """CLIError for --imitate flags that contradict each other or the run's env and algorithm."""
    if args.imitate < 0 or args.imitate_rounds <= 0 or (args.imitate_epochs is not None and args.imitate_epochs <= 0):
        raise CLIError("--imitate must be >= 0 (0: off), --imitate-rounds > 0 and --imitate-epochs > 0")
    given = [f"--imitate-{name.replace('_', '-')}" for name in NEEDS_IMITATE if _given(args, name)]
    if given and not args.imitate:
        raise CLIError(f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to --imitate's fit: "
                       "give --imitate STEPS")
    for name in LABEL_SHAPING:
        if args.imitate_teacher and _given(args, name):
            raise CLIError(f"--imitate-{name.replace('_', '-')} shapes the reference driver's labels; "
                           "--imitate-teacher's labels are checkpoints': give one of them")
    if args.imitate and (not args.env.startswith(IMITABLE) or args.algo not in ("hybrid", "ppo")):
        raise CLIError(f"--imitate needs a single-car drivesim env ({', '.join(IMITABLE)}), whose reference driver "
                       f"is the expert, and a rollout algorithm (hybrid or ppo); got --env {args.env} --algo {args.algo}")


def label_driver_options(args) -> dict:
    """The ReferenceDriver keywords of the label-shaping flags given (none: labels as it drives)."""
    options = {}
    for name, keywords in LABEL_SHAPING.items():
        if _given(args, name):
            value = getattr(args, f"imitate_{name}")
            options.update(zip(keywords, value if len(keywords) > 1 else (value,)))
    return options


def imitation_metadata(args) -> dict:
    """The checkpoint's record of how its labels were made: the expert, then each flag given."""
    record = {"imitation": "dagger", "imitation_teacher": args.imitate_teacher or "reference driver"}
    for name in (*LABEL_SHAPING, *FIT_OPTIONS):
        value = getattr(args, f"imitate_{name}")
        if value:  # a flag not given is not recorded (a given hazard weight is > 0, a floor of 0 the default)
            record[f"imitation_{name}"] = list(value) if isinstance(value, tuple) else value
    return record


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
    expert_kwargs = label_driver_options(args)  # labels shaped by --imitate-margins, --imitate-pace, ...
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
                             imitation_metadata(args),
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
        log.write("round,beta,steps,episodes,terminated,new_state_loss,fit_loss,seconds,fit_seconds\n")

        done: list = []

        def report(r):
            done.append(r)
            log.write(f"{r.round},{r.beta:g},{r.steps},{r.episodes},{r.terminated:.4f},{r.new_state_loss:.6g},"
                      f"{r.fit_loss:.6g},{r.seconds:.2f},{r.fit_seconds:.2f}\n")
            log.flush()
            echo(f"imitation round {r.round + 1}/{args.imitate_rounds}: expert share {r.beta:.2f}, {r.steps:,} steps, "
                 f"{r.episodes} episodes ({r.terminated:.0%} crashed), loss on new states {r.new_state_loss:.4f}, "
                 f"after fit {r.fit_loss:.4f} ({r.seconds:.0f} s, the fit {r.fit_seconds:.0f} s)")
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
