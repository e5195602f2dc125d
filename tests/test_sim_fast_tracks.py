"""Fast circuits (drivesim.tracks.generate_fast_track, ``"fast:SEED"``): long sweeping bends
where a car runs at its top speed, which the star-shaped and switchback tracks never reach."""

import gymnasium as gym
import numpy as np

import drivesim
from drivesim.polyline import smoothed_curvature
from drivesim.tracks import FAST_MIN_RADIUS, GENERATORS, generate_fast_track, generate_track, load_track

from test_sim_switchback import digest, digest_in_another_process


def test_a_seed_gives_the_same_fast_circuit_in_another_process_and_seeds_differ():
    assert digest_in_another_process("fast:77") == digest(generate_fast_track(77))
    assert len({digest(generate_fast_track(s)) for s in range(20)}) == 20
    assert digest(generate_fast_track(5)) != digest(generate_track(5))  # its own stream of draws


def test_every_fast_circuit_is_long_and_round():
    """Two hundred seeds build (Track.from_points validates them), each bend keeps FAST_MIN_RADIUS,
    and the laps are 1-2.5 km: 3 times the star-shaped tracks' 0.4-0.9 km."""
    assert "fast" in GENERATORS
    lengths = []
    for seed in range(200):
        track = load_track(f"fast:{seed}")
        assert track.name == track.source == f"fast:{seed}"
        assert 10.0 <= track.width <= 14.0
        assert 1.0 / smoothed_curvature(track.centerline, absolute=True).max() >= FAST_MIN_RADIUS - 1e-6
        lengths.append(track.length)
    assert 1000.0 < min(lengths) and max(lengths) < 2500.0
    assert max(generate_track(s).length for s in range(200)) < min(lengths)


def test_the_reference_driver_laps_a_fast_circuit_mostly_above_32_m_s():
    """What the generator is for: in the shipped recipe's world the reference driver is above 32 m/s
    for none of 78,905 steps (bench/reference_passes.py, 40 episodes; bench/RESULTS.md, fifteenth
    session); here for about half the lap."""
    env = gym.make("drivesim/Track-v0", track="fast:1000000")
    driver, speeds = drivesim.ReferenceDriver(env), []
    obs, info = env.reset(seed=0)
    while info.get("laps", 0) < 1:
        obs, _, terminated, truncated, info = env.step(driver(obs))
        speeds.append(info["speed"])
        assert not (terminated or truncated)
    assert info["collisions"] == 0 and info["lap_times"][0] < 70.0
    assert np.mean(np.array(speeds) > 32.0) > 0.4
