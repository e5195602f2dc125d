"""Evaluate a driving checkpoint against the reference driver on held-out generated tracks
and write its evaluation table and learning curve (how the shipped drivers' files in
drivesim_cli/pretrained/ were made).

    python bench/eval_pretrained.py --checkpoint drivesim_cli/pretrained/hybrid-robust-driver.pt \
        --randomize full --tracks 100 --workers 2 --out drivesim_cli/pretrained         # pretrained
    python bench/eval_pretrained.py --checkpoint drivesim_cli/pretrained/hybrid-driver.pt \
        --run runs/pretrained --tracks 100 --name plain --out drivesim_cli/pretrained   # pretrained-plain

The tracks are generator seeds 2,000,000 and up: outside RandomTrack-v0's training range
and apart from the 1,000,000+ tracks that training used to pick its best checkpoint. Both
drivers drive them with the checkpoint's readings (its observation settings); with
``--randomize SPEC`` they drive the same tracks again in that randomised world (the same
draws for both), each table broken down by condition.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import agents  # noqa: E402
import drivesim  # noqa: E402
from drivesim.evaluation import (TEST_SEED_START, evaluation_table, heldout_tracks, parallel_lap_trials,  # noqa: E402
                                 randomized_settings)
from drivesim.plots import plot_learning_curve  # noqa: E402
from robust_driver import CheckpointDriver, checkpoint_readings  # noqa: E402


def trained(ckpt: dict) -> str:
    """How the checkpoint was trained: its RL env steps, or a DAgger actor's labelled steps (``--imitate``)."""
    counters = ckpt["counters"]
    if not counters["steps"] and counters.get("imitation_steps"):
        return f"{counters['imitation_steps']:,} labelled steps of DAgger (`drivesim train --imitate`), `{ckpt['algo']}`'s actor"
    return f"{counters['steps']:,} env steps of `{ckpt['algo']}`"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, type=Path)
    ap.add_argument("--run", type=Path, help="the training run directory (for the learning curve)")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--randomize", default="none", help="also drive the tracks with this randomize= spec (e.g. full)")
    ap.add_argument("--workers", type=int, default=1, help="processes (the results do not depend on it)")
    ap.add_argument("--name", default="", help="the files written are evaluation-NAME.md, .json and "
                                               "learning_curve-NAME.png (default: evaluation.md, ...)")
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args()
    suffix = f"-{args.name}" if args.name else ""
    args.out.mkdir(parents=True, exist_ok=True)
    tracks = heldout_tracks(args.tracks, start=TEST_SEED_START)
    ckpt = agents.load_checkpoint(args.checkpoint)
    readings = checkpoint_readings(args.checkpoint)
    agent_name = f"pretrained hybrid ({args.checkpoint.name})"
    t = time.perf_counter()

    def tables(**world) -> tuple[str, dict]:
        mine = parallel_lap_trials(CheckpointDriver(str(args.checkpoint)), tracks, workers=args.workers, **world)
        ref = parallel_lap_trials(drivesim.ReferenceDriver, tracks, workers=args.workers, **world)
        return evaluation_table(mine, ref, agent_name=agent_name)

    table, data = tables(**readings)
    command = (f"python bench/eval_pretrained.py --checkpoint {args.checkpoint}"
               + (f" --run {args.run}" if args.run else "") + f" --tracks {args.tracks}"
               + (f" --randomize {args.randomize}" if args.randomize != "none" else "")
               + (f" --name {args.name}" if args.name else "") + f" --out {args.out}")
    header = (f"# The pretrained hybrid driver on {args.tracks} held-out tracks\n\n"
              f"Checkpoint `{args.checkpoint.name}`: {trained(ckpt)} on `{ckpt['env_id']}`; tracks `{tracks[0]}` to "
              f"`{tracks[-1]}`, never trained on nor used to select the checkpoint. Command: `{command}`.\n\n")
    if args.randomize != "none":
        world = randomized_settings(readings, args.randomize)
        table_r, data_r = tables(**world)
        table += (f"\n## The same test tracks with `randomize=\"{args.randomize}\"`\n\nGrip, sensor noise and dropout, "
                  "actuator delay, road width, obstacles and traffic drawn at each track's reset (`drivesim.randomize`), "
                  "the same draws for both drivers.\n\n" + table_r)
        data["randomized"] = {"randomize": args.randomize, **data_r}
    (args.out / f"evaluation{suffix}.md").write_text(header + table)
    (args.out / f"evaluation{suffix}.json").write_text(json.dumps(data, indent=2) + "\n")
    if args.run is not None:
        plot_learning_curve(args.run, args.out / f"learning_curve{suffix}.png", title="pretrained hybrid driver: training")
    print(table.split("\n\n")[0])
    print(table.split("\n\n")[1])
    print(f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()
