"""Issue 9's simulator inputs: track size, non-UTF-8 files, obstacles off or across the track,
every numeric setting's range, and seeds out of range are clear errors naming the field."""

import dataclasses
import math
import time

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim.config import EnvConfig, EnvConfigError, Integer, Real
from drivesim.tracks import MAX_LENGTH, Track, TrackError, load_track
from scenarios import ScenarioError, load_scenario


def ring(radius: float, n: int = 64) -> list[list[float]]:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1).tolist()


def write_track(tmp_path, points, width=14.0, extra=""):
    p = tmp_path / "t.toml"
    p.write_text(f'name = "t"\nwidth = {width}\ncenterline = {points!r}\n{extra}')
    return p


@pytest.mark.parametrize("points, problem", [
    ([[0.0, 0.0], [1e12, 0.0], [1e12, 1e12], [0.0, 1e12]], "from the origin"),
    (ring(160_000.0), "from the origin"),  # a ring of about 1,000 km
    (ring(90_000.0), "too long"),
    (ring(MAX_LENGTH / 2 / math.pi * 1.05), "too long"),
    (ring(200.0, n=20_000), "too many points"),
])
def test_huge_tracks_are_refused_at_once(tmp_path, points, problem):
    p = write_track(tmp_path, points)
    t0 = time.perf_counter()
    with pytest.raises(TrackError, match=f"centerline: .*{problem}"):
        load_track(str(p))
    with pytest.raises(TrackError, match=problem) as info:
        gym.make("drivesim/Track-v0", track=str(p))
    assert info.value.key == "track"
    assert time.perf_counter() - t0 < 10.0  # a guard against the old minutes-long hang, not a speed test


def test_the_largest_allowed_track_still_builds():
    track = Track.from_points("big", 14.0, ring(MAX_LENGTH / 2 / math.pi * 0.95, n=400))
    env = drivesim.DriveEnv(track=track)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_a_track_wider_than_the_limit_is_refused():
    with pytest.raises(TrackError, match="width: 500 m is wider"):
        Track.from_points("wide", 500.0, ring(2000.0))


def test_a_non_utf8_track_file_is_a_clear_error(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "caf\xe9"\nwidth = 14.0\n'.encode("latin-1"))
    with pytest.raises(TrackError, match="not UTF-8 text"):
        load_track(str(p))
    with pytest.raises(TrackError, match="not UTF-8") as info:
        gym.make("drivesim/Track-v0", track=str(p))
    assert info.value.key == "track"
    s = tmp_path / "s.toml"
    s.write_text(f'description = "x"\n[env]\ntrack = "{p}"\n')
    with pytest.raises(ScenarioError, match="not UTF-8") as err:
        load_scenario(s)
    assert err.value.field == "env.track"


@pytest.mark.parametrize("obstacle, problem", [
    ({"s": 60.0, "offset": 40.0, "length": 1.0, "width": 1.0}, "off the track"),
    ({"x": 5000.0, "y": 5000.0, "length": 1.0, "width": 1.0}, "off the track"),
    ({"s": 60.0, "offset": 0.0, "length": 1.0, "width": 14.0}, "blocks the track"),
    ({"s": 60.0, "offset": 0.5, "length": 1.0, "width": 11.5}, "blocks the track"),
])
def test_obstacles_off_or_across_the_track_are_refused(tmp_path, obstacle, problem):
    with pytest.raises(TrackError, match=f"obstacles\\[0\\]: {problem}") as info:
        gym.make("drivesim/Track-v0", track="oval", obstacles=[obstacle])
    assert info.value.key == "obstacles"
    fields = ", ".join(f"{k} = {v}" for k, v in obstacle.items())
    p = write_track(tmp_path, ring(120.0), extra=f"[[obstacles]]\n{fields.replace(', ', chr(10))}\n")
    with pytest.raises(TrackError, match=f"obstacles\\[0\\]: {problem}"):
        load_track(str(p))
    s = tmp_path / "s.toml"
    s.write_text(f'description = "x"\n[env]\ntrack = "oval"\nobstacles = [{{{fields}}}]\n')
    with pytest.raises(ScenarioError, match=problem) as err:
        load_scenario(s)
    assert err.value.field == "env.obstacles"


def test_an_obstacle_that_leaves_room_is_accepted():
    env = gym.make("drivesim/Track-v0", track="oval", obstacles=[{"s": 60.0, "offset": 3.0, "length": 1.0, "width": 4.0}])
    assert len(env.unwrapped.obstacles) == 1


NUMERIC = [f for f in dataclasses.fields(EnvConfig) if isinstance(f.metadata["check"], (Real, Integer))]


def test_every_numeric_setting_has_a_documented_range():
    assert len(NUMERIC) >= 14
    for f in NUMERIC:
        check = f.metadata["check"]
        assert check.lo is not None and check.hi is not None, f.name
        assert f"{check.hi:g}" in check.describe() or f"{check.hi:,}" in check.describe()


@pytest.mark.parametrize("field", [f.name for f in NUMERIC])
def test_values_beyond_a_settings_range_name_it(field):
    check = next(f for f in NUMERIC if f.name == field).metadata["check"]
    span = max(abs(check.hi), 1.0)
    for value in (check.hi + span, check.lo - span):
        if isinstance(check, Integer):
            value = int(value)
        with pytest.raises(EnvConfigError) as info:
            EnvConfig(**{field: value})
        assert info.value.key == field


@pytest.mark.parametrize("kwargs, key", [
    ({"action_delay": 10**9}, "action_delay"),
    ({"physics_hz": 0.001, "policy_hz": 0.001}, "physics_hz"),
    ({"physics_hz": 1e7}, "physics_hz"),
    ({"policy_hz": 0.001}, "policy_hz"),
    ({"policy_hz": 1e7, "physics_hz": 1e7}, "physics_hz"),
    ({"start_noise": 1e6}, "start_noise"),
    ({"friction": 1e6}, "friction"),
    ({"friction": (0.5, 100.0)}, "friction"),
    ({"sensor_noise": 1e9}, "sensor_noise"),
    ({"num_rays": 10**6}, "num_rays"),
    ({"track": "random:-1"}, "track"),
    ({"track": f"random:{2**70}"}, "track"),
])
def test_the_issues_examples_name_the_key(kwargs, key):
    with pytest.raises(EnvConfigError) as info:
        gym.make("drivesim/Track-v0", **kwargs)
    assert info.value.key == key


def test_a_seed_range_beyond_int64_names_the_key():
    with pytest.raises(EnvConfigError, match="track_seed_range") as info:
        gym.make("drivesim/RandomTrack-v0", track_seed_range=(0, 2**70))
    assert info.value.key == "track_seed_range"
    env = gym.make("drivesim/RandomTrack-v0", track_seed_range=(2**63 - 2, 2**63))
    env.reset(seed=0)
    assert env.unwrapped.track_seed >= 2**63 - 2
