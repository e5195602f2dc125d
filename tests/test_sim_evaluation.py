"""Lap trials on held-out tracks (drivesim.evaluation)."""

import math

import numpy as np
import pytest

import drivesim
from drivesim.evaluation import HELDOUT_SEED_START, heldout_tracks, lap_trials, relative_lap_times, summary


def test_heldout_tracks_lie_outside_the_training_range():
    env = drivesim.RandomTrackEnv()
    low, high = env.config.track_seed_range
    seeds = [int(t.split(":")[1]) for t in heldout_tracks(5)]
    assert seeds == list(range(HELDOUT_SEED_START, HELDOUT_SEED_START + 5))
    assert all(not (low <= s < high) for s in seeds)
    with pytest.raises(ValueError, match="count"):
        heldout_tracks(0)
    assert heldout_tracks(2, generator="switchback") == [f"switchback:{HELDOUT_SEED_START + i}" for i in range(2)]
    with pytest.raises(ValueError, match="generator='spiral': unknown"):
        heldout_tracks(2, generator="spiral")


def test_reference_driver_completes_clean_laps_and_standing_still_does_not():
    tracks = heldout_tracks(2)
    ref = lap_trials(lambda env: drivesim.ReferenceDriver(env), tracks)
    assert [r.completed for r in ref] == [True, True]
    assert all(r.collisions == 0 and 10.0 < r.lap_time < 200.0 for r in ref)
    assert summary(ref)["completion"] == 1.0
    assert relative_lap_times(ref, ref) == [1.0, 1.0]

    standing = lap_trials(lambda env: (lambda obs: np.zeros(2, np.float32)), tracks[:1], max_steps=50)
    (trial,) = standing
    assert not trial.completed and math.isnan(trial.lap_time) and trial.steps == 50
    s = summary(standing)
    assert s["completion"] == 0.0 and math.isnan(s["mean_lap_time"])
    assert trial.to_dict()["lap_time"] is None


def test_crashing_driver_fails_with_its_collision_counted():
    # full throttle, full left lock: into the wall, which ends the episode
    crash = lap_trials(lambda env: (lambda obs: np.array([1.0, 1.0], np.float32)), heldout_tracks(1))
    assert not crash[0].completed and crash[0].collisions >= 1
    assert crash[0].lap_progress < 0.5


def test_lap_trials_refuse_an_env_that_is_not_drivesim():
    with pytest.raises(ValueError, match="not a drivesim env"):
        lap_trials(lambda env: (lambda obs: 0), ["x"], env_id="CartPole-v1")


def test_parallel_lap_trials_are_the_serial_ones_in_order():
    from drivesim.evaluation import TEST_SEED_START, parallel_lap_trials

    tracks = heldout_tracks(3, TEST_SEED_START)
    settings = {"randomize": "full", "max_steps": 60}
    serial = lap_trials(drivesim.ReferenceDriver, tracks, **settings)
    parallel = parallel_lap_trials(drivesim.ReferenceDriver, tracks, workers=2, **settings)
    assert [t.to_dict() for t in parallel] == [t.to_dict() for t in serial]
    assert [t.track for t in parallel] == tracks
    with pytest.raises(ValueError, match="workers"):
        parallel_lap_trials(drivesim.ReferenceDriver, tracks, workers=0)
