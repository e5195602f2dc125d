"""``drivesim render``: run one episode and write it as an H.264 mp4.

    drivesim render --env drivesim/Track-v0 --track hairpins --driver reference --seed 0 --out lap.mp4
    drivesim render --checkpoint runs/ppo/checkpoint.pt --seed 3 --out agent.mp4 --view chase
"""

from __future__ import annotations

import argparse
from typing import Any

from drivesim_cli import CLIError
from drivesim_cli.checks import checkpoint_env_id, make_env, writable_file
from drivesim_cli.checks import seed as seed_type

DEFAULT_ENV = "drivesim/Track-v0"


def add_render_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("render", help="render an episode to an H.264 mp4",
                              description="Run one episode with a driver (reference, random) or a trained checkpoint "
                                          "and write it as an H.264 mp4 at the env's frame rate.")
    p.add_argument("--env", default=None, metavar="ID",
                   help=f"Gymnasium id (default: the checkpoint's env, else {DEFAULT_ENV})")
    p.add_argument("--track", default=None, metavar="NAME|FILE",
                   help="drivesim track: built-in name, .toml file or random:SEED (default: the env's)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--driver", choices=["reference", "random"], default=None,
                     help="classical reference driver or random actions (default: reference)")
    who.add_argument("--checkpoint", default=None, metavar="PATH", help="a trained agent's checkpoint, or 'pretrained' (the shipped driver)")
    p.add_argument("--seed", type=seed_type, default=0, help="episode seed, >= 0 (default 0)")
    p.add_argument("--out", default="episode.mp4", metavar="FILE.mp4",
                   help="output file (default episode.mp4); written beside and renamed when complete, so an existing "
                        "file is replaced only by a finished video")
    p.add_argument("--max-steps", type=int, default=None, metavar="N", help="stop after N steps")
    p.add_argument("--view", choices=["track", "chase"], default="track", help="camera (default track)")
    p.add_argument("--size", type=int, default=400, metavar="PX", help="frame size in pixels, square (default 400)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    out = args.out
    if not out.lower().endswith(".mp4"):
        raise CLIError(f"--out must name an .mp4 file, got {out!r}")
    if args.size < 16 or args.size > 4096:
        raise CLIError(f"--size must be 16..4096 pixels, got {args.size}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CLIError(f"--max-steps must be >= 1, got {args.max_steps}")
    writable_file(out, "--out")
    policy = None
    env_kwargs: dict[str, Any] = {}
    env_id = args.env
    if args.checkpoint is not None:
        from drivesim_cli.checkpoints import resolve_checkpoint

        import agents

        checkpoint = resolve_checkpoint(args.checkpoint)
        try:
            policy = agents.load_policy(checkpoint)
        except Exception as err:  # CheckpointError and friends: a user-facing problem with the file
            raise CLIError(f"--checkpoint {args.checkpoint!r}: {err}") from None
        if env_id is None:
            env_id = checkpoint_env_id(policy.env_id, checkpoint)
            env_kwargs = dict(policy.env_kwargs or {})
    env_id = env_id or DEFAULT_ENV
    from drivesim.registration import env_class, fixed_track_env

    drivesim_class = env_class(env_id)
    env_kwargs["render_mode"] = "rgb_array"
    if drivesim_class is not None:
        if policy is not None and args.env is not None:  # another env: with the readings it was trained with
            from drivesim import observation_settings

            env_kwargs.update(observation_settings(policy.env_kwargs or {}))
        env_kwargs["render_size"] = args.size
        env_kwargs["render_view"] = args.view
        if args.track is not None:
            if drivesim_class.random_track and args.env is not None:
                raise CLIError(f"--track does not apply to {env_id} (use drivesim/Track-v0 --track random:SEED)")
            env_id, env_kwargs = fixed_track_env(env_id, env_kwargs, args.track)
    elif args.track is not None:
        raise CLIError(f"--track applies to drivesim envs only, not {env_id!r}")
    env = make_env(env_id, env_kwargs)

    if policy is None:
        driver = args.driver or "reference"
        if driver == "reference":
            from drivesim import DriveEnv, ReferenceDriver

            if not isinstance(env.unwrapped, DriveEnv):
                raise CLIError(f"--driver reference drives drivesim envs only, not {env_id!r} (use --driver random)")
            policy = ReferenceDriver(env)
        else:
            env.action_space.seed(args.seed)
            space = env.action_space
            policy = lambda obs: space.sample()  # noqa: E731

    from drivesim.video import record_episode

    try:
        result = record_episode(env, policy, out, seed=args.seed, progress=not args.no_progress, max_steps=args.max_steps)
    except ValueError as err:  # e.g. a policy whose action is NaN: the env refuses it; --out is untouched
        raise CLIError(f"the episode stopped: {err} ({out} was not written)") from None
    finally:
        env.close()
    info = result["info"]
    extra = ""
    if "laps" in info:
        laps = ", ".join(f"{t:.2f} s" for t in info.get("lap_times", []))
        extra = f"; laps {info['laps']}" + (f" ({laps})" if laps else "") + f", collisions {info.get('collisions', 0)}"
    print(f"wrote {out}: {result['frames']} frames at {result['fps']:g} fps ({result['codec']}), "
          f"{result['steps']} steps, return {result['return']:.2f}{extra}")
    return 0
