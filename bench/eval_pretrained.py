"""Evaluate a driving checkpoint against the reference driver on held-out generated tracks
and write its evaluation table and learning curve (how the shipped pretrained driver's
files in drivesim_cli/pretrained/ were made).

    python bench/eval_pretrained.py --checkpoint drivesim_cli/pretrained/hybrid-driver.pt \
        --run runs/pretrained --tracks 100 --out drivesim_cli/pretrained

The tracks are generator seeds 2,000,000 and up: outside RandomTrack-v0's training range
and apart from the 1,000,000+ tracks that training used to pick its best checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
import drivesim  # noqa: E402
from drivesim.evaluation import TEST_SEED_START, evaluation_table, heldout_tracks, lap_trials  # noqa: E402
from drivesim.plots import plot_learning_curve  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, type=Path)
    ap.add_argument("--run", type=Path, help="the training run directory (for the learning curve)")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    tracks = heldout_tracks(args.tracks, start=TEST_SEED_START)
    policy = agents.load_policy(args.checkpoint)
    t = time.perf_counter()
    mine = lap_trials(lambda env: policy, tracks)
    ref = lap_trials(lambda env: drivesim.ReferenceDriver(env), tracks)
    table, data = evaluation_table(mine, ref, agent_name=f"pretrained hybrid ({args.checkpoint.name})")
    ckpt = agents.load_checkpoint(args.checkpoint)
    header = (f"# The pretrained hybrid driver on {args.tracks} held-out tracks\n\n"
              f"Checkpoint `{args.checkpoint.name}`: {ckpt['counters']['steps']:,} env steps of `{ckpt['algo']}` on "
              f"`{ckpt['env_id']}`; tracks `{tracks[0]}` to `{tracks[-1]}`, never trained on nor used to select the "
              f"checkpoint. Command: `python bench/eval_pretrained.py --checkpoint {args.checkpoint} "
              f"--run {args.run} --tracks {args.tracks} --out {args.out}`.\n\n")
    (args.out / "evaluation.md").write_text(header + table)
    (args.out / "evaluation.json").write_text(json.dumps(data, indent=2) + "\n")
    if args.run is not None:
        plot_learning_curve(args.run, args.out / "learning_curve.png", title="pretrained hybrid driver: training")
    print(table.split("\n\n")[0])
    print(table.split("\n\n")[1])
    print(f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()
