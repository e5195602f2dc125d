"""Several controllable cars on one track: drivesim.parallel_env (PettingZoo) and its
Gymnasium vector view drivesim/MultiCar-v0 (one sub-env a car, for a shared policy)."""

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import drivesim
from drivesim.config import EnvConfigError


def test_passes_pettingzoo_parallel_api_test_with_and_without_traffic():
    parallel_api_test(drivesim.parallel_env(num_cars=3, track="oval"), num_cycles=200)
    parallel_api_test(drivesim.parallel_env(num_cars=2, track="oval", traffic=3), num_cycles=200)


def test_agents_have_track_v0s_spaces():
    env = drivesim.parallel_env(num_cars=4, track="hairpins", num_rays=8)
    single = gym.make("drivesim/Track-v0", track="hairpins", num_rays=8)
    assert env.possible_agents == ["car_0", "car_1", "car_2", "car_3"]
    for agent in env.possible_agents:
        assert env.observation_space(agent) == single.observation_space
        assert env.action_space(agent) == single.action_space
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.possible_agents)
    assert set(infos["car_2"]) >= {"laps", "lap_progress", "collisions", "collisions_by", "speed", "clearance", "progress"}


def test_one_car_drives_exactly_like_track_v0():
    """The agents' cars are the traffic layer's bodies with the ego car's tyre model: alone on
    the track, car_0 reproduces Track-v0's trajectory."""
    single = gym.make("drivesim/Track-v0", track="hairpins").unwrapped
    multi = drivesim.parallel_env(num_cars=1, track="hairpins")
    o1, _ = single.reset(seed=3)
    o2, _ = multi.reset(seed=3)
    np.testing.assert_array_equal(o1, o2["car_0"])
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = (rng.uniform(-1, 1, 2) * [0.2, 1.0]).astype(np.float32)
        o1, r1, t1, _, _ = single.step(a)
        o2, r2, t2, _, _ = multi.step({"car_0": a})
        np.testing.assert_allclose(o1, o2["car_0"], atol=1e-6)
        assert r1 == pytest.approx(r2["car_0"], abs=1e-9) and t1 == t2["car_0"]


def test_cars_see_and_push_each_other_with_their_own_collisions_and_ends():
    env = drivesim.parallel_env(num_cars=2, track="oval", start_noise=0.0)
    obs, _ = env.reset(seed=0)
    right = 0  # the first ray points right, where car_1 stands beside car_0
    assert obs["car_0"][right] < 0.1 < obs["car_1"][right]
    # car_0 steers into car_1; car_1 drives straight on
    for _ in range(60):
        actions = {a: np.array([-1.0 if a == "car_0" else 0.0, 0.6], np.float32) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        if terms.get("car_0"):
            break
    assert terms["car_0"] and infos["car_0"]["collisions_by"]["car"] >= 1
    assert "car_0" not in env.agents
    assert infos["car_1"]["collisions_by"]["car"] >= 1  # pushed: its own count (it goes on or ends by its own rule)
    assert infos["car_1"]["collisions"] >= 1 and terms["car_1"]  # terminate_on_collision applies to each car


def test_a_crashed_car_leaves_the_others_driving():
    env = drivesim.parallel_env(num_cars=2, track="oval")
    env.reset(seed=1)
    for _ in range(200):
        actions = {a: np.array([1.0, 1.0] if a == "car_0" else [0.0, 0.3], np.float32) for a in env.agents}
        _, _, terms, _, infos = env.step(actions)
        if terms.get("car_0"):
            break
    assert terms["car_0"] and infos["car_0"]["collisions_by"]["wall"] == 1 and env.agents == ["car_1"]
    progress = infos["car_1"]["progress"]
    for _ in range(20):
        obs, _, terms, _, infos = env.step({"car_1": np.array([0.0, 0.3], np.float32)})
    assert infos["car_1"]["progress"] > progress and not terms["car_1"]
    assert obs["car_1"][:16].min() > 0.02  # the parked wreck is nowhere to be seen


def _rollout(seed, steps=120, **kwargs):
    env = drivesim.parallel_env(num_cars=3, track="oval", **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acc = []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: (rng.uniform(-1, 1, 2) * [0.3, 1.0]).astype(np.float32) for a in env.agents}
        obs, rewards, *_ = env.step(actions)
        acc += [np.concatenate([obs[a], [rewards[a]]]) for a in sorted(obs)]
    return np.concatenate(acc).tobytes().hex()


def test_same_seed_same_trajectory_in_another_process():
    code = textwrap.dedent("""
        import json, sys
        sys.path.insert(0, "tests")
        from test_sim_multi import _rollout
        print(json.dumps(_rollout(5, traffic=2, sensor_noise=0.1)))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    here = _rollout(5, traffic=2, sensor_noise=0.1)
    assert json.loads(out.stdout) == here
    assert here != _rollout(6, traffic=2, sensor_noise=0.1)


def test_scripted_traffic_drives_beside_the_agents():
    env = drivesim.parallel_env(num_cars=2, track="oval", traffic=[{"s": 80.0, "behaviour": "calm", "speed": 10.0}])
    env.reset(seed=0)
    fleet = env.fleet
    assert fleet.n == 3 and list(fleet.controlled) == [True, True, False]
    s0 = fleet.s[2]
    for _ in range(40):  # 2 s
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert fleet.s[2] > s0 + 15.0  # the traffic car drives itself at about 10 m/s
    with pytest.raises(EnvConfigError, match="start grid"):
        drivesim.parallel_env(num_cars=4, track="oval", traffic=[{"s": env.track.length - 8.0, "offset": 2.0}])


@pytest.mark.parametrize("kwargs, key", [
    ({"num_cars": 0}, "num_cars"), ({"num_cars": 2.0}, "num_cars"), ({"num_cars": 33}, "num_cars"),
    ({"num_cars": 2, "render_mode": "rgb_array"}, "render_mode"), ({"num_cars": 2, "randomize": "mild"}, "randomize"),
    ({"num_cars": 2, "frcition": 1.0}, "frcition"), ({"num_cars": 2, "track": "../tracks/narrow.toml"}, "track"),
])
def test_bad_settings_are_refused_naming_the_key(kwargs, key):
    with pytest.raises((EnvConfigError, TypeError)) as err:
        drivesim.parallel_env(**kwargs)
    assert key in str(err.value)


def test_actions_must_be_for_the_live_agents():
    env = drivesim.parallel_env(num_cars=2, track="oval")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        env.step({"car_0": np.zeros(2, np.float32)})
    with pytest.raises(ValueError, match="car_7"):
        env.step({"car_0": np.zeros(2), "car_1": np.zeros(2), "car_7": np.zeros(2)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"car_0": np.array([np.nan, 0.0]), "car_1": np.zeros(2)})


def test_vector_view_autoresets_each_car_in_the_same_step():
    envs = gym.make_vec("drivesim/MultiCar-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        track="oval", max_steps=30)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    assert envs.single_observation_space == gym.make("drivesim/MultiCar-v0", track="oval").observation_space
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 19)
    crash = np.array([[1.0, 1.0], [0.0, 0.4], [0.0, 0.4]], np.float32)  # car_0 into the wall
    ended = np.zeros(3, int)
    for _ in range(80):
        obs, rewards, terms, truncs, infos = envs.step(crash)
        done = terms | truncs
        for i in np.flatnonzero(done):
            ended[i] += 1
            assert infos["_final_obs"][i] and infos["final_obs"][i].shape == (19,)
            assert not np.array_equal(infos["final_obs"][i], obs[i])  # obs[i] starts the next episode
            assert infos["time"][i] == 0.0 and infos["progress"][i] == 0.0
    assert ended[0] >= 2 and ended[1] >= 1  # car_0 crashed and came back; the others truncated at 30 steps
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((2, 2), np.float32))
