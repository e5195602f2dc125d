"""Results broken down by condition (drivesim.conditions): what an episode was driven in, and the bands."""

import math

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim.conditions import band_of, breakdown, breakdown_table, episode_conditions
from drivesim.evaluation import TEST_SEED_START, Episode, LapTrial, evaluation_table, heldout_tracks, lap_trials

PLAIN = {"friction": 1.0, "sensor_noise": 0.0, "sensor_dropout": 0.0, "action_delay": 0, "width": 12.0,
         "obstacles": 0, "traffic": 0}


def _trial(track, completed, lap_time, collisions=0, **conditions):
    return LapTrial(track=track, seed=0, completed=completed, lap_time=lap_time, collisions=collisions,
                    lap_progress=1.0 if completed else 0.4, episode_return=0.0, steps=100,
                    conditions={**PLAIN, **conditions})


def _rows(rows, condition):
    return {r["band"]: r for r in rows if r["condition"] == condition}


def test_breakdown_groups_episodes_by_band():
    trials = [_trial("a", True, 40.0, friction=0.3, traffic=5),
              _trial("b", False, math.nan, collisions=1, friction=0.35, sensor_noise=0.3),
              _trial("c", True, 50.0, friction=0.9, traffic=2)]
    reference = [_trial("a", True, 32.0), _trial("b", True, 45.0), _trial("c", True, 50.0)]
    rows = breakdown(trials, reference)

    grip = _rows(rows, "friction")
    assert list(grip) == ["ice/snow (<0.4)", "dry (>=0.7)"]  # no episode on a wet road: no row
    ice = grip["ice/snow (<0.4)"]
    assert ice["episodes"] == 2 and ice["clean_laps"] == 0.5 and ice["mean_lap_time"] == 40.0
    assert ice["collisions"] == 1 and ice["reference_clean_laps"] == 1.0
    assert ice["lap_time_ratio"] == pytest.approx(40.0 / 32.0)  # only the track both lapped
    assert grip["dry (>=0.7)"]["lap_time_ratio"] == 1.0

    traffic = _rows(rows, "traffic")
    assert {b: r["episodes"] for b, r in traffic.items()} == {"none": 1, "1-3": 1, "4+": 1}
    assert traffic["none"]["clean_laps"] == 0.0 and math.isnan(traffic["none"]["mean_lap_time"])
    assert _rows(rows, "sensor_noise")["rain, spray (>=0.2 m)"]["episodes"] == 1
    assert all(sum(r["episodes"] for r in rows if r["condition"] == c) == 3 for c in {r["condition"] for r in rows})

    table = breakdown_table(trials, reference, rows=rows)
    assert "| tyre grip (x dry asphalt) | ice/snow (<0.4) | 2 | 50% | 40.00 | 1 | 100% | 1.250 |" in table
    assert "|  | 4+ | 1 | 100% | 40.00 | 0 |" in table


def test_breakdown_of_episodes_counts_a_collision_after_the_lap_as_unclean():
    ep = dict(seed=0, episode_return=0.0, steps=10, terminated=False, truncated=True, conditions=PLAIN)
    episodes = [Episode(track="a", laps=2, lap_times=[40.0, 39.0], collisions=0, **ep),
                Episode(track="b", laps=1, lap_times=[44.0], collisions=1, **ep)]
    (grip,) = _rows(breakdown(episodes), "friction").values()
    assert grip["episodes"] == 2 and grip["clean_laps"] == 0.5 and grip["mean_lap_time"] == 40.0


def test_breakdown_refuses_results_it_cannot_group():
    with pytest.raises(ValueError, match="no conditions"):
        breakdown([LapTrial("a", 0, True, 40.0, 0, 1.0, 0.0, 10)])
    with pytest.raises(ValueError, match="same episodes"):
        breakdown([_trial("a", True, 40.0)], [])
    assert band_of("friction", 0.7) == "dry (>=0.7)" and band_of("sensor_noise", 0.0) == "none"


def test_conditions_of_a_plain_env_are_its_settings():
    env = gym.make("drivesim/Track-v0", track="oval", friction=0.3, sensor_noise=0.5, action_delay=3, traffic=4)
    _, info = env.reset(seed=0)
    c = episode_conditions(env, info)
    env.close()
    assert c == {"friction": 0.3, "sensor_noise": 0.5, "sensor_dropout": 0.0, "action_delay": 3, "width": 14.0,
                 "obstacles": 0, "traffic": 4}
    assert band_of("friction", c["friction"]) == "ice/snow (<0.4)"


def test_randomised_conditions_are_the_draws_and_the_same_for_every_driver():
    tracks = heldout_tracks(3, TEST_SEED_START)
    env = gym.make("drivesim/Track-v0", track=tracks[0], randomize="full")
    _, info = env.reset(seed=0)
    drawn, c = info["randomization"], episode_conditions(env, info)
    env.close()
    assert c["friction"] == drawn["friction"] and c["width"] == drawn["width"]
    assert c["sensor_noise"] == drawn["sensor_noise"] and c["action_delay"] == drawn["action_delay"]
    assert c["obstacles"] == len(drawn["obstacles"]) and c["traffic"] == len(drawn.get("traffic", []))

    # a lap trial records them; another driver on the same tracks meets the same conditions
    reference = lap_trials(lambda env: drivesim.ReferenceDriver(env), tracks, randomize="full", max_steps=40)
    standing = lap_trials(lambda env: (lambda obs: np.zeros(2, np.float32)), tracks, randomize="full", max_steps=40)
    assert reference[0].conditions == c
    assert [t.conditions for t in reference] == [t.conditions for t in standing]
    assert len({t.conditions["friction"] for t in reference}) == 3  # each track its own draws
    text, data = evaluation_table(standing, reference)
    assert "By condition" in text and "| tyre grip (x dry asphalt) |" in text
    assert sum(r["episodes"] for r in data["breakdown"] if r["condition"] == "traffic") == 3
    assert data["tracks"][0]["agent"]["conditions"] == c
