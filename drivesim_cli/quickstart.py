"""``drivesim quickstart``: the main job, end to end.

Trains the hybrid agent to drive on random tracks (the shipped driving preset), evaluating
it on held-out tracks as it learns, then writes into ``--out``:

    run/              the training run (checkpoint.pt, best.pt, episodes.csv, heldout.csv, tb/)
    learning_curve.png
    evaluation.md     the best checkpoint against the reference driver on held-out test tracks, plain
                      and randomised (``--eval-randomize``), broken down by condition
    evaluation.json
    lap.mp4           the trained car driving a lap of the oval (H.264)

They are made in a hidden staging folder inside ``--out`` and moved into place when the
whole job has finished, so that an interrupted or failed quickstart leaves ``--out`` as it
was (a previous quickstart's outputs are replaced only by complete new ones).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sys
import time
from pathlib import Path

from drivesim_cli import CLIError
from drivesim_cli.checks import seed as seed_type
from drivesim_cli.checks import writable_dir

DEFAULT_ENV = "drivesim/RandomTrack-v0"
DEFAULT_STEPS = 1_000_000  # the pretrained driver's budget (its recipe also pins the preset's earlier rollout shape)


def add_quickstart_parser(sub) -> None:
    from agents import ALGORITHMS

    from drivesim_cli.driving import add_heldout_randomize_argument

    p = sub.add_parser("quickstart", help="the main job: train a driver, plot, evaluate, render",
                       description="Train the hybrid agent to drive (a few minutes on 2 cores), evaluate it on held-out "
                                   "tracks against the reference driver, plot its learning curve and render a lap.")
    p.add_argument("--out", default="runs/quickstart", help="output directory (default runs/quickstart)")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help=f"training budget in env steps (default {DEFAULT_STEPS:,})")
    p.add_argument("--seed", type=seed_type, default=0)
    p.add_argument("--algo", default="hybrid", choices=ALGORITHMS)
    p.add_argument("--env", default=DEFAULT_ENV, help=f"a drivesim env id (default {DEFAULT_ENV})")
    p.add_argument("--heldout", type=int, default=20, metavar="N", help="held-out tracks for evaluation (default 20)")
    p.add_argument("--eval-every", type=int, default=100_000, metavar="STEPS",
                   help="held-out evaluation period in env steps (default 100,000)")
    from drivesim.randomize import PRESETS

    p.add_argument("--eval-randomize", default="full", choices=tuple(PRESETS),
                   help="also evaluate on the test tracks with this randomize= preset, broken down by condition "
                        "('none': only the plain tracks; default full)")
    add_heldout_randomize_argument(p)
    p.add_argument("--video-track", default="oval", help="track of the rendered lap (default oval)")
    p.add_argument("--no-video", action="store_true", help="skip the mp4")
    p.set_defaults(func=run)


def run(args) -> int:
    from drivesim import is_drivesim_env

    if args.steps <= 0:
        raise CLIError(f"--steps must be positive, got {args.steps}")
    if args.eval_every < 1:
        raise CLIError(f"--eval-every must be positive, got {args.eval_every}")
    if args.heldout < 1:
        raise CLIError(f"--heldout must be at least 1, got {args.heldout}")
    if not is_drivesim_env(args.env):
        raise CLIError(f"--env {args.env!r} is not a drivesim env")
    out = Path(args.out)
    writable_dir(out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    # Everything is made in a staging folder inside --out and moved into place only when the
    # whole job is done: an interrupted or failed quickstart leaves a previous one untouched.
    stage = out / f".quickstart-{secrets.token_hex(4)}"
    os.mkdir(stage, 0o777)  # the umask applies (mkdtemp's 0700 would stick to run/)
    try:
        outputs = _quickstart(args, stage, out)
        _publish(stage, out, outputs)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return 0


def _quickstart(args, stage: Path, out: Path) -> list[str]:
    """Train, plot, evaluate and render into ``stage``; texts name the final paths in ``out``."""
    import agents
    from drivesim import ReferenceDriver
    from drivesim.evaluation import TEST_SEED_START, evaluation_table, heldout_tracks, lap_trials, randomized_settings
    from drivesim.plots import plot_learning_curve

    from drivesim_cli.driving import HeldoutEvaluator
    from drivesim_cli.driving import heldout_randomize

    run_dir = stage / "run"
    tracks = heldout_tracks(args.heldout)
    every = args.eval_every
    from tqdm import tqdm

    echo = lambda msg: tqdm.write(msg, file=sys.stderr)  # noqa: E731  (keeps the progress bar intact)
    t0 = time.perf_counter()
    echo(f"[1/4] training {args.algo} on {args.env} for {args.steps:,} steps, seed {args.seed}; "
         f"held-out check on {len(tracks)} tracks every {every:,} steps"
         + (f", plain and with randomize={args.heldout_randomize}" if args.heldout_randomize not in (None, "none") else ""))
    try:
        evaluator = HeldoutEvaluator(run_dir, tracks, echo=lambda m: echo("      " + m),
                                     randomize=heldout_randomize(args.heldout_randomize))
    except ValueError as err:
        raise CLIError(f"--heldout-randomize: {err}") from None
    try:
        result = agents.train(args.env, args.algo, seed=args.seed, steps=args.steps, out_dir=run_dir,
                              callback=evaluator, callback_every=every)
    except agents.ConfigError as err:
        raise CLIError(str(err)) from None
    finally:
        evaluator.close()
    best = run_dir / "best.pt"
    checkpoint = best if best.exists() else result.checkpoint
    final_checkpoint = out / "run" / checkpoint.name

    echo("[2/4] plotting the learning curve")
    plot_learning_curve(run_dir, stage / "learning_curve.png", title=f"{args.algo} on {args.env}, seed {args.seed}")

    # the best checkpoint was picked on `tracks`: judge it on others, never seen at all
    test_tracks = heldout_tracks(args.heldout, start=TEST_SEED_START)
    echo(f"[3/4] evaluating {checkpoint.name} and the reference driver on {len(test_tracks)} test tracks")
    policy = agents.load_policy(checkpoint)
    mine = lap_trials(lambda env: policy, test_tracks)
    ref = lap_trials(lambda env: ReferenceDriver(env), test_tracks)
    agent_name = f"{args.algo} ({checkpoint.name})"
    table, data = evaluation_table(mine, ref, agent_name=agent_name)
    header = (f"# Evaluation of {final_checkpoint}\n\nTrained {result.steps:,} env steps in {result.train_seconds:.0f} s "
              f"on {args.env} (seed {args.seed}); best checkpoint picked on held-out tracks {tracks[0]} to "
              f"{tracks[-1]}; evaluated on test tracks {test_tracks[0]} to {test_tracks[-1]}, seen by neither.\n\n")
    report = {"checkpoint": str(final_checkpoint), "steps": result.steps, "train_seconds": result.train_seconds, **data}
    if args.eval_randomize != "none":  # the same tracks in a randomised world: where does it fail?
        echo(f"      and on the same tracks with randomize={args.eval_randomize!r}")
        spec = args.eval_randomize
        world = randomized_settings({}, spec)
        table_r, data_r = evaluation_table(lap_trials(lambda env: policy, test_tracks, **world),
                                           lap_trials(lambda env: ReferenceDriver(env), test_tracks, **world),
                                           agent_name=agent_name)
        table += (f"\n## The same test tracks with `randomize=\"{spec}\"`\n\nGrip, sensor noise and dropout, actuator "
                  "delay, road width, obstacles and traffic drawn at each track's reset (`drivesim.randomize`), the same "
                  "draws for both drivers.\n\n" + table_r)
        report["randomized"] = {"randomize": spec, **data_r}
    (stage / "evaluation.md").write_text(header + table)
    (stage / "evaluation.json").write_text(json.dumps(report, indent=2))
    outputs = ["run", "learning_curve.png", "evaluation.md", "evaluation.json"]
    if not args.no_video:
        _render_lap(policy, args.video_track, stage / "lap.mp4", echo)
        outputs.append("lap.mp4")
    echo(f"done in {time.perf_counter() - t0:.0f} s")
    print(table)
    print("wrote:")
    for label, path in (("checkpoint", final_checkpoint), ("learning curve", out / "learning_curve.png"),
                        ("evaluation", out / "evaluation.md"), ("evaluation (JSON)", out / "evaluation.json"),
                        ("video", None if args.no_video else out / "lap.mp4"), ("TensorBoard", out / "run" / "tb")):
        if path is not None:
            print(f"  {label:18s} {path}")
    print("this recipe trains on plain generated tracks; how such a driver fares on wet roads, with noisy sensors, "
          "obstacles and traffic, and the shipped robust driver for that world (--checkpoint pretrained) with its "
          "recipe (ten 13-20-minute imitations of the reference driver, distilled into one network: about 1 h 50 min on "
          "2 cores): drivesim_cli/pretrained/README.md")
    return outputs


def _publish(stage: Path, out: Path, names: list[str]) -> None:
    """Move the finished outputs from ``stage`` into ``out``, each replacing its old copy
    (an old run/ goes into the stage, which is then removed)."""
    for name in names:
        target = out / name
        if (stage / name).is_dir() and target.is_dir():
            os.replace(target, stage / f"old-{name}")
        os.replace(stage / name, target)


def _render_lap(policy, track: str, path: Path, echo) -> Path:
    """Render the policy's first lap of ``track`` (one second past the line), or the whole
    attempt if it never completes one."""
    import gymnasium as gym

    from drivesim.evaluation import lap_trial
    from drivesim.tracks import TrackError
    from drivesim.video import record_episode

    try:
        probe = gym.make("drivesim/Track-v0", track=track)
    except TrackError as err:
        raise CLIError(str(err)) from None
    trial = lap_trial(probe, policy, seed=0)
    fps = probe.metadata["render_fps"]
    probe.close()
    echo(f"[4/4] rendering {'a lap' if trial.completed else 'an attempt'} of {track} to {path}")
    env = gym.make("drivesim/Track-v0", track=track, render_mode="rgb_array")
    try:
        record_episode(env, policy, path, seed=0, max_steps=trial.steps + int(fps))
    finally:
        env.close()
    return path
