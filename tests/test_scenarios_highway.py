"""highway-env scenarios in the registry: continuous steering + throttle, 1-D lidar observations."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import scenarios
from scenarios.highway import HIGHWAY_SCENARIOS

NAMES = sorted(HIGHWAY_SCENARIOS)


def test_the_required_scenarios_are_there():
    assert {"highway", "merge", "roundabout", "intersection", "racetrack"} <= set(NAMES)
    listed = {s.name for s in scenarios.list_scenarios("highway-env")}
    assert set(NAMES) <= listed


@pytest.mark.parametrize("name", NAMES)
def test_resets_and_steps_with_continuous_actions(name):
    gym_id, kwargs = scenarios.resolve_env(name)
    assert gym_id == f"scenarios:scenario/{name}-v0"
    env = gym.make(gym_id, **kwargs)
    try:
        assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (2,)
        assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
        assert len(env.observation_space.shape) == 1
        base = env.unwrapped
        assert type(base.action_type).__name__ == "ContinuousAction"
        assert base.action_type.longitudinal and base.action_type.lateral
        assert type(base.observation_type).__name__ == "LidarObservation"
        obs, info = env.reset(seed=0)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        rng = np.random.default_rng(0)
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            assert env.observation_space.contains(obs)
            assert np.isfinite(reward)
            for key in ("collisions", "speed", "progress", "time"):
                assert key in info
            if terminated or truncated:
                break
    finally:
        env.close()


def test_action_order_is_steering_then_throttle():
    def run(action, steps=5):
        env = scenarios.make("highway")
        env.reset(seed=1)
        v = env.unwrapped.vehicle
        h0, s0 = v.heading, v.speed
        for _ in range(steps):
            env.step(np.array(action, dtype=np.float32))
        v = env.unwrapped.vehicle
        out = v.heading - h0, v.speed - s0
        env.close()
        return out

    left_h, left_s = run([1.0, 0.0])
    right_h, _ = run([-1.0, 0.0])
    assert left_h > 0.05 and right_h < -0.05  # steering is the first component
    _, fast = run([0.0, 1.0])
    _, slow = run([0.0, -1.0])
    assert fast > 1.0 and slow < -1.0  # throttle is the second


def test_same_names_through_gymnasium_in_a_fresh_process():
    code = ("import gymnasium as gym, numpy as np; env = gym.make('scenarios:scenario/racetrack-v0'); "
            "o, _ = env.reset(seed=0); o, *_ = env.step(np.zeros(2, np.float32)); print(o.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith(f"({scenarios.make('racetrack').observation_space.shape[0]},)")


def test_stays_headless_and_renders_offscreen():
    env = scenarios.make("roundabout", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.ndim == 3 and frame.shape[2] == 3
