"""The reference driver's clean laps on randomised test tracks: are the presets drivable?

    .venv/bin/python bench/randomized_reference.py --randomize full --tracks 100

One lap trial per test track (generator seeds 2,000,000 and up, ``Track-v0`` with
``randomize=``, episode seed 0: the same conditions for every driver); prints the summary and
each failure with what was drawn. Results: bench/RESULTS.md.
"""

import argparse
import json

import gymnasium as gym

import drivesim
from drivesim.evaluation import TEST_SEED_START, heldout_tracks, lap_trials, summary

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--randomize", default="full", help="a preset name or a JSON table")
parser.add_argument("--tracks", type=int, default=100)
args = parser.parse_args()
spec = json.loads(args.randomize) if args.randomize.startswith("{") else args.randomize
results = lap_trials(lambda env: drivesim.ReferenceDriver(env), heldout_tracks(args.tracks, TEST_SEED_START),
                     randomize=spec)
for r in results:
    if not r.completed:
        drawn = gym.make("drivesim/Track-v0", track=r.track, randomize=spec).reset(seed=0)[1]["randomization"]
        print(f"not clean: {r.track} collisions={r.collisions} lap_progress={r.lap_progress:.2f} steps={r.steps} "
              f"drawn={json.dumps(drawn)}")
print(f"randomize={args.randomize}:", json.dumps(summary(results)))
