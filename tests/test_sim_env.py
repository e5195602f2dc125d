"""The Gymnasium envs: API, registration, determinism, reward, laps, collisions, bad input."""

import math
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import drivesim
from drivesim import DriveEnv, RandomTrackEnv

INFO_KEYS = {"laps", "lap_progress", "lap_time", "lap_times", "collisions", "speed", "clearance", "progress", "time", "track"}


def rollout_digest(env_id, seed, steps=150, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acc = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32) * [0.3, 1.0])
        acc.append(obs)
        acc.append(np.array([r, info["progress"]], np.float32))
        if term or trunc:
            obs, _ = env.reset()
    return np.concatenate(acc).tobytes().hex()


@pytest.mark.parametrize("env_id", ["drivesim/Track-v0", "drivesim/RandomTrack-v0"])
def test_check_env_passes_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode="rgb_array", render_size=64)
        check_env(env.unwrapped)
        env2 = gym.make(env_id)
        check_env(env2.unwrapped)


def test_spaces_and_info_keys():
    env = gym.make("drivesim/Track-v0", num_rays=16)
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.observation_space.shape == (19,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert set(info) >= INFO_KEYS
    assert info["laps"] == 0 and info["track"] == "oval" and info["clearance"] > 4.0
    obs, r, term, trunc, info = env.step(np.array([0.0, 1.0], np.float32))
    assert set(info) >= INFO_KEYS
    assert isinstance(info["laps"], int) and isinstance(info["collisions"], int) and isinstance(info["lap_times"], list)
    assert info["time"] == pytest.approx(0.05) and info["speed"] > 0
    assert env.metadata["render_fps"] == 20
    assert gym.make("drivesim/Track-v0", policy_hz=10, physics_hz=100).metadata["render_fps"] == 10


def test_fresh_subprocess_can_make_by_module_prefix():
    code = textwrap.dedent("""
        import gymnasium as gym
        env = gym.make("drivesim:drivesim/Track-v0")
        obs, info = env.reset(seed=0)
        env2 = gym.make("drivesim:drivesim/RandomTrack-v0")
        env2.reset(seed=0)
        print(obs.shape[0], info["track"])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split() == ["19", "oval"]


def test_same_seed_same_trajectory_in_another_process():
    here = [rollout_digest("drivesim/Track-v0", 7, track="hairpins"), rollout_digest("drivesim/RandomTrack-v0", 3, steps=60)]
    code = textwrap.dedent("""
        import sys
        sys.path.insert(0, %r)
        import drivesim
        from test_sim_env import rollout_digest
        print(rollout_digest("drivesim/Track-v0", 7, track="hairpins"))
        print(rollout_digest("drivesim/RandomTrack-v0", 3, steps=60))
    """ % (str(__import__("pathlib").Path(__file__).parent),))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split() == here
    assert rollout_digest("drivesim/Track-v0", 8, track="hairpins") != here[0]


def test_reset_with_same_seed_repeats_after_collisions():
    env = gym.make("drivesim/Track-v0", terminate_on_collision=False)
    traj = []
    for _ in range(2):
        obs, _ = env.reset(seed=5)
        seq = [obs]
        for k in range(120):
            obs, *_ = env.step([1.0, 1.0])  # into the wall and along it
            seq.append(obs)
        traj.append(np.array(seq))
    assert np.array_equal(traj[0], traj[1])


def test_vector_envs():
    fns = [lambda: gym.make("drivesim/Track-v0", track="flow"), lambda: gym.make("drivesim/RandomTrack-v0")]
    for cls in (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv):
        venv = cls(fns)
        obs, info = venv.reset(seed=[1, 2])
        assert obs.shape == (2, 19) and obs.dtype == np.float32
        for _ in range(5):
            obs, r, term, trunc, info = venv.step(np.tile([[0.0, 1.0]], (2, 1)).astype(np.float32))
        assert r.shape == (2,) and np.all(r > 0)
        assert list(info["laps"]) == [0, 0]
        venv.close()


def test_bad_actions():
    env = gym.make("drivesim/Track-v0")
    env.reset(seed=0)
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.0]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, np.float32))
    with pytest.raises(ValueError, match="2 elements"):
        env.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError):
        env.step("fast")
    # out of range is clipped: the same as the bounds
    a, b = gym.make("drivesim/Track-v0"), gym.make("drivesim/Track-v0")
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    for _ in range(20):
        oa, ra, *_ = a.step(np.array([7.0, 100.0]))
        ob, rb, *_ = b.step(np.array([1.0, 1.0]))
    assert np.array_equal(oa, ob) and ra == rb


def test_bad_kwargs_name_the_key():
    with pytest.raises(TypeError, match="'num_ray'"):
        gym.make("drivesim/Track-v0", num_ray=8)
    for key, value in [("friction", -1.0), ("num_rays", 0), ("fov", 400.0), ("sensor_dropout", 1.5),
                       ("physics_hz", 50.0), ("render_view", "cockpit"),
                       ("max_steps", 2.5), ("ray_range", float("nan")), ("terminate_on_collision", "yes")]:
        with pytest.raises(ValueError, match=f"{key}="):
            gym.make("drivesim/Track-v0", **{key: value})
    with pytest.raises(ValueError, match="render_mode="):
        DriveEnv(render_mode="human")
    with pytest.raises(drivesim.TrackError, match="start \\(env keyword\\): start: .* does not fit"):
        DriveEnv(start=(0.0, 30.0, 0.0))
    with pytest.raises(drivesim.TrackError, match="obstacles\\[0\\]: overlaps the start pose"):
        DriveEnv(obstacles=[{"s": 0.0, "offset": 0.0, "length": 2.0, "width": 2.0}])
    with pytest.raises(drivesim.TrackError, match="nope: track: unknown built-in track"):
        gym.make("drivesim/Track-v0", track="nope")
    with pytest.raises(TypeError, match="'track' is not accepted"):
        gym.make("drivesim/RandomTrack-v0", track="oval")


def test_physics_and_policy_rates():
    env = DriveEnv(physics_hz=120, policy_hz=10)
    assert env.substeps == 12 and env.step_dt == pytest.approx(0.1)
    env.reset(seed=0)
    _, _, _, _, info = env.step([0.0, 1.0])
    assert info["time"] == pytest.approx(0.1)


def test_forward_progress_is_rewarded_and_a_lap_is_worth_progress_reward():
    env = DriveEnv(track="oval", start_noise=0.0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        _, r, term, trunc, info = env.step([0.0, 1.0])
        total += r
    assert not term
    assert total > 0
    assert total == pytest.approx(100.0 * info["progress"] / env.track.length)
    assert info["progress"] == pytest.approx(env.car.body.position.x, rel=0.02)  # straight from x=0


def test_driving_backwards_is_negative():
    env = DriveEnv(track="oval", start=(0.0, 0.0, 180.0), start_noise=0.0)  # facing the wrong way
    env.reset(seed=0)
    rewards = [env.step([0.0, 1.0])[1] for _ in range(60)]
    assert sum(rewards) < -1.0 and all(r <= 1e-9 for r in rewards)
    env2 = DriveEnv(track="oval", start_noise=0.0)
    env2.reset(seed=0)
    rewards = [env2.step([0.0, -1.0])[1] for _ in range(60)]  # reversing
    assert sum(rewards) < -0.5


def test_circling_in_place_earns_about_nothing():
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    wide = drivesim.Track.from_points("wide", 40.0, np.stack([150 * np.cos(a), 150 * np.sin(a)], 1).tolist())
    env = DriveEnv(track=wide, terminate_on_collision=False, start_noise=0.0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(400):  # 20 s of full-lock circles, about 10 m across
        _, r, term, _, info = env.step([1.0, 0.15])
        total += r
        assert abs(info["progress"]) < 12.0  # never accumulates
    assert not term and info["collisions"] == 0 and info["laps"] == 0
    x, y = env.car.body.position
    displacement = math.hypot(x - 150.0, y)
    assert displacement < 12.0
    assert abs(total) <= 100.0 * (displacement + 0.5) / wide.length  # a lap is worth 100: this is ~1


def test_spinning_the_body_on_the_spot_earns_nothing():
    env = DriveEnv(track="oval", start_noise=0.0)
    env.reset(seed=0)
    total = 0.0
    for k in range(200):
        env.car.body.angle = k * 0.3  # spin in place
        env.car.body.velocity = (0.0, 0.0)
        _, r, _, _, _ = env.step([0.0, 0.0])
        total += r
    assert abs(total) < 1e-6


def test_lap_detection_and_back_and_forth_over_the_line():
    env = DriveEnv(track="oval", start_noise=0.0, max_steps=5000)
    env.reset(seed=0)
    # back and forth over the start line: no lap
    for throttle in (-1.0, 1.0, -1.0, 1.0):
        for _ in range(40):
            _, _, term, _, info = env.step([0.0, throttle])
        assert not term
    assert info["laps"] == 0 and info["lap_times"] == []
    driver = drivesim.ReferenceDriver(env)
    laps_seen = []
    for _ in range(5000):
        _, _, term, trunc, info = env.step(driver(None))
        laps_seen.append(info["laps"])
        if info["laps"] == 2 or term or trunc:
            break
    assert info["laps"] == 2 and info["collisions"] == 0
    assert len(info["lap_times"]) == 2 and 20.0 < info["lap_times"][1] < 60.0
    assert info["progress"] >= 2 * env.track.length
    assert info["lap_progress"] < 0.05 and info["lap_time"] < 1.0
    first = laps_seen.index(1)
    assert laps_seen[first - 1] == 0


def test_wall_collision_terminates_or_is_penalised():
    env = DriveEnv(track="oval", start_noise=0.0)
    env.reset(seed=0)
    for k in range(200):
        _, r, term, trunc, info = env.step([1.0, 1.0])  # hard left into the inner wall
        if term:
            break
    assert term and not trunc and info["collisions"] == 1
    assert r < -5.0 and info["clearance"] == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0])

    env = DriveEnv(track="oval", start_noise=0.0, terminate_on_collision=False, collision_penalty=3.0)
    env.reset(seed=0)
    penalties = 0
    for k in range(200):
        _, r, term, trunc, info = env.step([1.0, 1.0])
        assert not term
        penalties += r < -1.0
    assert info["collisions"] >= 1 and penalties >= 1


def test_obstacle_collision_counts():
    env = DriveEnv(track="oval", start_noise=0.0, obstacles=[{"s": 30.0, "offset": 0.0, "length": 2.0, "width": 4.0}])
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, _, info = env.step([0.0, 1.0])
        if term:
            break
    assert term and info["collisions"] == 1
    assert 24.0 < env.car.body.position.x < 30.0


def test_truncation_at_max_steps():
    env = DriveEnv(max_steps=10)
    env.reset(seed=0)
    for k in range(10):
        _, _, term, trunc, _ = env.step([0.0, 0.3])
        assert not term
        assert trunc == (k == 9)


def test_no_input_makes_the_physics_explode():
    rng = np.random.default_rng(0)
    for track in ("hairpins", "oval"):
        env = DriveEnv(track=track, terminate_on_collision=False, max_steps=100_000)
        env.reset(seed=1)
        xmin, ymin, xmax, ymax = env.track.bounds()
        for k in range(3000):
            a = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.5, 50.0, 2) if k % 200 < 150 else rng.uniform(-1, 1, 2)
            obs, r, term, trunc, info = env.step(a)
            x, y = env.car.body.position
            assert math.isfinite(x) and math.isfinite(y) and np.all(np.isfinite(obs)) and math.isfinite(r)
            assert env.observation_space.contains(obs)
            assert xmin <= x <= xmax and ymin <= y <= ymax
            _, _, lat = env.track.project(x, y)
            assert abs(lat) < env.track.half_width  # the walls hold the car
            if term:
                env.reset()


def test_escaping_the_world_terminates_as_a_collision():
    env = DriveEnv(track="oval", start_noise=0.0, terminate_on_collision=False)
    env.reset(seed=0)
    env.car.body.position = (0.0, 500.0)  # teleported out (e.g. tunnelled)
    obs, r, term, trunc, info = env.step([0.0, 0.0])
    assert term and info["collisions"] == 1 and r < 0
    assert np.all(np.isfinite(obs))


def test_sensor_noise_and_dropout_use_the_env_rng():
    clean = DriveEnv(start_noise=0.0)
    noisy = DriveEnv(start_noise=0.0, sensor_noise=0.5)
    oc, _ = clean.reset(seed=0)
    on, _ = noisy.reset(seed=0)
    assert not np.array_equal(oc[:16], on[:16])
    assert np.abs(oc[:16] - on[:16]).max() < 0.1
    assert np.array_equal(on, DriveEnv(start_noise=0.0, sensor_noise=0.5).reset(seed=0)[0])
    dropped = DriveEnv(start_noise=0.0, sensor_dropout=1.0)
    od, _ = dropped.reset(seed=0)
    assert np.all(od[:16] == 1.0)


def test_random_track_env_draws_new_tracks_from_its_seed_range():
    env = RandomTrackEnv(track_seed_range=(1000, 2000))
    seeds = set()
    for k in range(4):
        _, info = env.reset(seed=k) if k == 0 else env.reset()
        seeds.add(env.track_seed)
        assert 1000 <= env.track_seed < 2000 and info["track"] == f"random:{env.track_seed}"
    assert len(seeds) >= 3
    env.reset(seed=0)
    first = env.track_seed
    env.reset(seed=0)
    assert env.track_seed == first


def test_track_object_and_start_override():
    t = drivesim.load_track("flow")
    env = DriveEnv(track=t, start={"x": float(t.centerline[100, 0]), "y": float(t.centerline[100, 1]),
                                   "heading": math.degrees(t.headings[100])}, start_noise=0.0)
    _, info = env.reset(seed=0)
    assert env.car.body.position.x == pytest.approx(t.centerline[100, 0])
    _, r, *_ = env.step([0.0, 1.0])
    assert r > 0


def test_action_delay():
    env = DriveEnv(start_noise=0.0, action_delay=2)
    env.reset(seed=0)
    for k in range(2):
        _, _, _, _, info = env.step([0.0, 1.0])
        assert info["speed"] == 0.0  # the throttle has not arrived yet
    _, _, _, _, info = env.step([0.0, 0.0])
    assert info["speed"] > 0.0
    ref = DriveEnv(start_noise=0.0)
    ref.reset(seed=0)
    ref.step([0.0, 1.0])
    assert ref.car.speed == pytest.approx(info["speed"])


def test_friction_range_is_drawn_at_each_reset():
    env = gym.make("drivesim/Track-v0", friction=(0.4, 1.0))
    seen = []
    for k in range(5):
        _, info = env.reset(seed=k)
        seen.append(info["friction"])
        assert 0.4 <= info["friction"] <= 1.0 and env.unwrapped.car.friction == info["friction"]
    assert len(set(seen)) == 5
    assert env.reset(seed=3)[1]["friction"] == seen[3]
    driver = drivesim.ReferenceDriver(env)
    obs, info = env.reset(seed=0)
    while info["laps"] < 1:
        obs, _, term, _, info = env.step(driver(obs))
        assert not term
    with pytest.raises(ValueError, match="friction="):
        gym.make("drivesim/Track-v0", friction=(1.0, 0.5))
    assert gym.make("drivesim/Track-v0", friction=0.5).reset(seed=0)[1]["friction"] == 0.5


def test_contact_penalty_charges_every_step_along_a_wall():
    def run(contact_penalty):
        env = DriveEnv(track="oval", start_noise=0.0, terminate_on_collision=False, collision_penalty=0.0,
                       contact_penalty=contact_penalty, progress_reward=0.0)
        env.reset(seed=0)
        rewards = [env.step([0.4, 0.6])[1] for _ in range(150)]  # into the inner wall, then scraping
        return rewards, env

    rewards, env = run(1.0)
    touching_steps = sum(r == -1.0 for r in rewards)
    assert touching_steps > 3 and sum(r for r in rewards) == -touching_steps
    assert touching_steps > env.collisions  # more than one charge per contact
    assert all(r == 0.0 for r in run(0.0)[0])
