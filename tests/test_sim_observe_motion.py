"""``observe_motion``, ``observe_grip``, ``observe_width``: what the car knows of itself and the road."""

import gymnasium as gym
import numpy as np
import pytest

import drivesim

from drivesim import observation_settings
from drivesim.env import GRIP_SCALE, MOTION_DIMS, WIDTH_SCALE


def test_off_by_default_and_on_it_appends_four_readings_and_changes_nothing_else():
    plain = gym.make("drivesim/Track-v0", track="oval")
    rich = gym.make("drivesim/Track-v0", track="oval", observe_motion=True)
    assert rich.observation_space.shape == (plain.observation_space.shape[0] + MOTION_DIMS,)
    o1, _ = plain.reset(seed=0)
    o2, _ = rich.reset(seed=0)
    assert np.array_equal(o1, o2[:-MOTION_DIMS]) and not o2[-MOTION_DIMS:].any()  # at rest, nothing commanded yet
    for k in range(45):  # the same world: the same readings and rewards, step for step
        action = np.array([0.3 if k > 30 else 0.0, 1.0], np.float32)
        s1, s2 = plain.step(action), rich.step(action)
        assert np.array_equal(s1[0], s2[0][:-MOTION_DIMS]) and s1[1:4] == s2[1:4]
        assert rich.observation_space.contains(s2[0])
    yaw, side, steer, throttle = s2[0][-MOTION_DIMS:]
    assert yaw > 0.05 and side > 0 and steer == pytest.approx(0.3) and throttle == pytest.approx(1.0)  # turning left


def test_the_last_command_is_the_one_sent_not_the_delayed_one_applied():
    env = gym.make("drivesim/Track-v0", track="oval", observe_motion=True, action_delay=3)
    env.reset(seed=0)
    obs = env.step(np.array([-0.5, 0.7], np.float32))[0]
    assert obs[-2:] == pytest.approx([-0.5, 0.7]) and env.unwrapped.car.throttle == 0.0  # still in the delay


def test_observation_settings_picks_the_readings_that_are_on():
    assert observation_settings({"observe_motion": True, "ray_hit_info": False, "friction": 0.5}) == {"observe_motion": True}
    assert observation_settings({}) == {}


def test_multicar_refuses_it_naming_the_setting():
    with pytest.raises(ValueError, match="observe_motion"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_motion=True)


def test_observe_grip_appends_the_grip_in_use_and_changes_nothing_else():
    plain = gym.make("drivesim/Track-v0", track="oval", friction=(0.3, 1.0))
    rich = gym.make("drivesim/Track-v0", track="oval", friction=(0.3, 1.0), observe_grip=True, observe_motion=True)
    assert rich.observation_space.shape == (plain.observation_space.shape[0] + MOTION_DIMS + 1,)
    grips = set()
    for seed in range(3):  # a new grip at every reset, read as friction / GRIP_SCALE
        o1, i1 = plain.reset(seed=seed)
        o2, i2 = rich.reset(seed=seed)
        assert i1["friction"] == i2["friction"] and np.array_equal(o1, o2[:-MOTION_DIMS - 1])
        for _ in range(20):
            s1, s2 = plain.step(np.array([0.1, 1.0], np.float32)), rich.step(np.array([0.1, 1.0], np.float32))
            assert np.array_equal(s1[0], s2[0][:-MOTION_DIMS - 1]) and s1[1:4] == s2[1:4]
            assert s2[0][-1] == pytest.approx(i2["friction"] / GRIP_SCALE) and rich.observation_space.contains(s2[0])
        grips.add(float(s2[0][-1]))
    assert len(grips) == 3
    high = gym.make("drivesim/Track-v0", track="oval", friction=4.0, observe_grip=True)
    assert high.reset(seed=0)[0][-1] == 1.0  # clipped into the space


def test_observe_grip_is_an_observation_setting_that_multicar_refuses():
    assert observation_settings({"observe_grip": True, "observe_motion": False}) == {"observe_grip": True}
    # the ray layout shapes the observation too: a 32-ray driver gets its 32 rays on every env
    assert observation_settings({"num_rays": 32, "fov": 180.0, "friction": 0.3}) == {"num_rays": 32, "fov": 180.0}
    with pytest.raises(ValueError, match="observe_grip"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_grip=True)


def test_observe_width_appends_the_road_width_of_the_episode_and_changes_nothing_else():
    plain = gym.make("drivesim/RandomTrack-v0", randomize="full")
    rich = gym.make("drivesim/RandomTrack-v0", randomize="full", observe_width=True)
    assert rich.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    widths = set()
    for seed in range(4):  # randomize narrows the road at each reset: the reading follows it
        o1, _ = plain.reset(seed=seed)
        o2, _ = rich.reset(seed=seed)
        width = rich.unwrapped.track.width
        assert np.array_equal(o1, o2[:-1]) and o2[-1] == pytest.approx(width / WIDTH_SCALE)
        s1, s2 = plain.step(np.array([0.0, 1.0], np.float32)), rich.step(np.array([0.0, 1.0], np.float32))
        assert np.array_equal(s1[0], s2[0][:-1]) and s2[0][-1] == pytest.approx(width / WIDTH_SCALE)
        assert rich.observation_space.contains(s2[0])
        widths.add(round(width, 3))
    assert len(widths) == 4
    assert observation_settings({"observe_width": True}) == {"observe_width": True}
    with pytest.raises(ValueError, match="observe_width"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_width=True)


def test_every_setting_that_appends_readings_is_listed_so_the_fast_path_and_parallel_env_refuse_it():
    from dataclasses import fields

    from drivesim import _batch
    from drivesim.config import EXTRA_READINGS, EnvConfig, extra_readings
    from drivesim.env import drive_spaces

    plain = EnvConfig()
    base = drive_spaces(plain)[0].shape[0]
    for f in fields(EnvConfig):  # every on/off or count setting, turned on: does the observation grow?
        if f.name == "num_rays" or type(f.default) not in (bool, int) or f.default not in (False, 0):
            continue
        turned_on = EnvConfig(**{f.name: True if f.default is False else 2})
        grows = drive_spaces(turned_on)[0].shape[0] > base
        assert grows == (f.name in EXTRA_READINGS), f.name
        if grows:
            assert extra_readings(turned_on) == {f.name: getattr(turned_on, f.name)}
    assert extra_readings(plain) == {}
    env = gym.make("drivesim/Track-v0", track="oval", observe_grip=True).unwrapped
    env.reset(seed=0)
    assert not _batch.is_fast(env)  # the fast path computes the rays and the car's three readings only
    env.close()
    with pytest.raises(ValueError, match="observe_grip"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_grip=True)


def test_observation_layout_names_where_each_block_of_readings_sits():
    from drivesim.env import observation_layout
    from drivesim.objects import OBJECT_DIMS

    kwargs = dict(track="oval", num_rays=16, ray_hit_info=True, observe_motion=True, observe_grip=True,
                  observe_route=True, observe_objects=3, observe_width=True, observe_pass_plan=True, friction=0.7)
    env = gym.make("drivesim/Track-v0", **kwargs)
    obs, info = env.reset(seed=0)
    layout = observation_layout(env.unwrapped.config)
    assert list(layout) == ["rays", "car", "ray_hit_info", "motion", "grip", "route", "objects", "width", "pass_plan"]
    assert layout["pass_plan"].stop == obs.shape[0] and sum(s.stop - s.start for s in layout.values()) == obs.shape[0]
    assert obs[layout["grip"]][0] == pytest.approx(0.7 / GRIP_SCALE)
    assert obs[layout["width"]][0] == pytest.approx(env.unwrapped.track.width / WIDTH_SCALE)
    assert layout["objects"].stop - layout["objects"].start == 3 * OBJECT_DIMS
    assert np.array_equal(obs[layout["rays"]], np.asarray(env.unwrapped.last_rays, np.float32))
    plain = observation_layout(gym.make("drivesim/Track-v0", track="oval").unwrapped.config)
    n = gym.make("drivesim/Track-v0", track="oval").unwrapped.config.num_rays
    assert plain == {"rays": slice(0, n), "car": slice(n, n + 3)}
