"""The hybrid agent learns to drive: a short run on random tracks, judged on held-out tracks."""

import numpy as np
import pytest

import agents
from drivesim.evaluation import heldout_tracks, lap_trials, summary

pytestmark = pytest.mark.slow


def test_short_hybrid_run_improves_the_heldout_return(tmp_path):
    tracks = heldout_tracks(3)
    seen = {}

    def evaluate(state):  # called after every update: judge the first (near-untrained) and the last policy
        if not seen or state.steps >= budget:
            policy = state.policy()
            seen[state.steps] = summary(lap_trials(lambda env: policy, tracks))

    budget = 245_760  # 240 rollouts: the 2,400 gradient steps that 61,440 env steps gave the preset before issue 12
    agents.train("drivesim/RandomTrack-v0", "hybrid", seed=0, steps=budget, out_dir=tmp_path, progress=False,
                 tensorboard=False, callback=evaluate, callback_every=1)
    first, last = seen[min(seen)], seen[max(seen)]
    assert min(seen) <= 1024 * 2 and max(seen) >= budget
    assert last["mean_return"] > first["mean_return"] + 5.0, (first, last)
    assert last["mean_lap_progress"] > first["mean_lap_progress"] + 0.1
