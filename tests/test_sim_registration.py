"""drivesim answers the questions about its env ids that the CLI and scenarios used to answer
themselves: is an id a drivesim env, which settings does it take, which env drives one track."""

import gymnasium as gym
import pytest

import drivesim
from drivesim import ReferenceDriver, fixed_track_env, is_drivesim_env
from drivesim.evaluation import lap_trials
from drivesim.registration import env_class


def test_is_drivesim_env_and_env_class():
    assert is_drivesim_env("drivesim/Track-v0") and is_drivesim_env("drivesim:drivesim/RandomTrack-v0")
    assert not is_drivesim_env("CartPole-v1") and not is_drivesim_env("drivesim/Nope-v0")
    assert env_class("drivesim/RandomTrack-v0") is drivesim.RandomTrackEnv
    assert env_class("drivesim/Track-v0").random_track is False


def test_fixed_track_env_of_a_random_track_env_keeps_the_other_settings():
    env_id, kwargs = fixed_track_env("drivesim:drivesim/RandomTrack-v0",
                                     {"track_seed_range": (0, 10), "friction": 0.8}, "hairpins")
    assert env_id == "drivesim:drivesim/Track-v0"
    assert kwargs == {"friction": 0.8, "track": "hairpins"}
    assert fixed_track_env("drivesim/Track-v0", {"track": "oval", "num_rays": 8}, "flow") == (
        "drivesim/Track-v0", {"track": "flow", "num_rays": 8})
    env = gym.make(env_id, **kwargs)
    assert env.unwrapped.track.name == "hairpins" and env.unwrapped.config.friction == 0.8
    env.close()
    with pytest.raises(ValueError, match="not a drivesim env"):
        fixed_track_env("CartPole-v1", {}, "oval")


def test_lap_trials_take_a_training_envs_id_and_settings():
    trials = lap_trials(lambda env: ReferenceDriver(env), ["oval"], env_id="drivesim/RandomTrack-v0",
                        track_seed_range=(0, 10), render_mode="rgb_array", friction=1.0)
    assert len(trials) == 1 and trials[0].completed and trials[0].track == "oval"


def test_check_env_kwargs_validates_without_building():
    cfg = drivesim.check_env_kwargs("drivesim:drivesim/Track-v0", {"track": "hairpins", "num_rays": 8})
    assert cfg.num_rays == 8
    with pytest.raises(drivesim.EnvConfigError) as info:
        drivesim.check_env_kwargs("drivesim/Track-v0", {"fov": 0})
    assert info.value.key == "fov"
    with pytest.raises(ValueError, match="not a drivesim env"):
        drivesim.check_env_kwargs("CartPole-v1", {})
