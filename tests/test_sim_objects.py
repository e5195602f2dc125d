"""``observe_objects``: the boxes and cars around the car as a perception stack's object list
gives them (:mod:`drivesim.objects`)."""

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim import EnvConfigError, observation_settings
from drivesim.objects import BEHIND, KIND_BOX, KIND_CAR, OBJECT_DIMS
from drivesim.tracks import Track

RADIUS, WIDTH = 60.0, 10.0
EMPTY = [0.0, 1.0, 0.0, 0.0, 0.0]


def _circle(radius=RADIUS) -> Track:
    a = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    return Track.from_points("circle", WIDTH, np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1))


def _env(count=2, radius=RADIUS, **kwargs):
    return gym.make("drivesim/Track-v0", track=_circle(radius), observe_objects=count, **kwargs)


def _slots(obs, count):
    return obs[-count * OBJECT_DIMS:].reshape(count, OBJECT_DIMS)


def _car_s(env):
    sim = env.unwrapped
    s, L = sim.track.project(*sim.car.body.position)[1], sim.track.length
    return (s + L / 2) % L - L / 2  # the start may be just before the line


def test_a_box_ahead_reads_its_kind_gap_and_edges_and_an_empty_slot_reads_nothing_there():
    env = _env(obstacles=[{"s": 40.0, "offset": 1.0, "length": 2.0, "width": 1.6}])
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    box, empty = _slots(obs, 2)
    half = WIDTH / 2
    assert box[0] == pytest.approx(KIND_BOX)
    assert box[1] * 50.0 == pytest.approx(40.0 - 1.0 - _car_s(env), abs=0.1)  # to its near end, of ray_range
    assert box[2] * half == pytest.approx(1.8, abs=0.05) and box[3] * half == pytest.approx(0.2, abs=0.05)
    assert box[4] == 0.0
    assert empty.tolist() == EMPTY


def test_a_car_reads_its_speed_and_the_nearest_object_comes_first():
    env = _env(obstacles=[{"s": 40.0, "offset": 1.0, "length": 2.0, "width": 1.6}],
               traffic=[{"s": 20.0, "offset": -2.0, "speed": 10.0, "desired_speed": 10.0}])
    obs, _ = env.reset(seed=0)
    car, box = _slots(obs, 2)
    assert car[0] == KIND_CAR and box[0] == pytest.approx(KIND_BOX)
    assert 0 < car[1] < box[1]
    assert car[1] * 50.0 == pytest.approx(20.0 - 2.25 - _car_s(env), abs=0.2)  # the car is 4.5 m long
    assert car[2] * WIDTH / 2 == pytest.approx(-2.0 + 0.9, abs=0.05) and car[3] * WIDTH / 2 == pytest.approx(-2.9, abs=0.05)
    assert car[4] == pytest.approx(10.0 / 50.0, abs=0.01)
    one = _env(count=1, obstacles=[{"s": 40.0, "offset": 1.0, "length": 2.0, "width": 1.6}],
               traffic=[{"s": 20.0, "offset": -2.0, "speed": 10.0, "desired_speed": 10.0}])
    assert _slots(one.reset(seed=0)[0], 1)[0].tolist() == pytest.approx(car.tolist())  # one slot: the nearest


def test_a_wall_hides_a_box_round_the_bend_until_the_car_can_see_it():
    # on a 60 m circle the inner wall (55 m) hides a point 70 m along the road from the car, not one 40 m along
    env = _env(count=1, ray_range=100.0, obstacles=[{"s": 70.0, "offset": 0.0, "length": 1.0, "width": 1.0}])
    obs, _ = env.reset(seed=0)
    assert _slots(obs, 1)[0].tolist() == EMPTY
    driver = drivesim.ReferenceDriver(env)
    driver.reset()
    gaps = []
    for _ in range(200):
        obs, *_ = env.step(driver(obs))
        slot = _slots(obs, 1)[0]
        if slot[0] > 0:
            gaps.append(slot[1] * 100.0)
    assert gaps and 40.0 < gaps[0] < 60.0  # first listed once in sight
    assert min(gaps) == pytest.approx(-BEHIND, abs=1.0)  # then kept till 15 m behind
    assert slot.tolist() == EMPTY  # and dropped


def test_out_of_range_objects_are_not_listed():
    env = _env(count=1, obstacles=[{"s": 52.0 + 10.0, "offset": 3.0, "length": 1.0, "width": 1.0}], ray_range=50.0)
    obs, _ = env.reset(seed=0)
    assert _slots(obs, 1)[0].tolist() == EMPTY


def test_object_range_reaches_past_the_rays_and_scales_the_gap_without_changing_the_rays():
    box = [{"s": 80.0, "offset": 3.0, "length": 1.0, "width": 1.0}]  # a 300 m circle: no wall hides it
    short, _ = _env(count=1, radius=300.0, obstacles=box).reset(seed=0)
    far_env = _env(count=1, radius=300.0, obstacles=box, object_range=90.0)
    far, _ = far_env.reset(seed=0)
    slot = _slots(far, 1)[0]
    assert slot[0] == pytest.approx(KIND_BOX)
    assert slot[1] * 90.0 == pytest.approx(80.0 - 0.5 - _car_s(far_env), abs=0.1)  # of object_range, not ray_range
    assert _slots(short, 1)[0].tolist() == EMPTY
    assert far[:-OBJECT_DIMS].tolist() == short[:-OBJECT_DIMS].tolist()  # the rays still reach 50 m
    with pytest.raises(EnvConfigError, match="object_range"):
        _env(object_range=-1.0)
    assert observation_settings({"observe_objects": 4, "object_range": 90.0}) == {"observe_objects": 4, "object_range": 90.0}


def test_sensor_noise_blurs_the_readings_reproducibly_and_changes_nothing_else():
    kwargs = dict(obstacles=[{"s": 40.0, "offset": 1.0, "length": 2.0, "width": 1.6}], sensor_noise=0.5)
    clean = _slots(_env(obstacles=kwargs["obstacles"]).reset(seed=0)[0], 2)[0]
    noisy = [_slots(_env(**kwargs).reset(seed=s)[0], 2)[0] for s in (0, 0, 1)]
    assert noisy[0].tolist() == noisy[1].tolist()  # the same seed, the same draw
    assert noisy[0].tolist() != noisy[2].tolist()
    for reading in noisy:
        assert reading[0] == clean[0]
        assert np.abs(reading[1:4] - clean[1:4]).max() < 3 * 0.5 / 5.0  # 3 sigma, in half widths
    plain = gym.make("drivesim/Track-v0", track="hairpins", randomize="full")
    rich = gym.make("drivesim/Track-v0", track="hairpins", randomize="full", observe_objects=3)
    o1, o2 = plain.reset(seed=3)[0], rich.reset(seed=3)[0]
    n = plain.observation_space.shape[0]
    assert rich.observation_space.shape == (n + 3 * OBJECT_DIMS,) and np.array_equal(o1, o2[:n])
    driver = drivesim.ReferenceDriver(rich)
    driver.reset()
    for _ in range(100):  # the same world: the object list's draws come after the rays'
        action = driver(o2)
        s1, s2 = plain.step(action), rich.step(action)
        o2 = s2[0]
        assert s1[1:4] == s2[1:4] and np.array_equal(s1[0], o2[:n])
        if s1[2]:
            break


def _errors_across(steps, seeds, **world):
    """Per seed, the noisy minus the clean left-edge reading of the first slot, at each of
    ``steps`` steps of a car standing still (the same world: noise changes only the readings)."""
    clean = _env(count=1, **world)
    truth = [_slots(clean.reset(seed=0)[0], 1)[0][2]] + [
        _slots(clean.step(np.zeros(2, np.float32))[0], 1)[0][2] for _ in range(steps - 1)]
    noisy = _env(count=1, sensor_noise=0.5, **world)
    out = []
    for seed in seeds:
        reads = [_slots(noisy.reset(seed=seed)[0], 1)[0][2]] + [
            _slots(noisy.step(np.zeros(2, np.float32))[0], 1)[0][2] for _ in range(steps - 1)]
        out.append(np.array(reads) - np.array(truth))
    return np.array(out)


def test_a_box_is_tracked_so_its_error_shrinks_as_it_is_read_again_and_a_car_is_read_afresh():
    one_box = [{"s": 40.0, "offset": 1.0, "length": 2.0, "width": 1.6}]
    box = _errors_across(30, range(40), obstacles=one_box)
    first, last = box[:, 0].std(), box[:, -1].std()
    assert first == pytest.approx(0.5 / (WIDTH / 2), rel=0.35)  # one reading: sigma, in half widths
    assert last < 0.35 * first  # thirty: sigma / sqrt(30) = 0.18 sigma
    again = _errors_across(30, [3, 3], obstacles=one_box)
    assert np.array_equal(again[0], again[1])  # reset forgets the tracks: the same seed reads the same
    car = _errors_across(30, range(40), traffic=[{"s": 20.0, "offset": -2.0, "speed": 0.0, "desired_speed": 0.0}])
    assert car[:, -1].std() > 0.6 * car[:, 0].std()


def test_bad_counts_are_refused_by_name_and_it_is_an_observation_setting():
    for bad in (-1, 1.5, True, 33):
        with pytest.raises(EnvConfigError, match="observe_objects"):
            _env(count=bad)
    assert observation_settings({"observe_objects": 4, "observe_route": False}) == {"observe_objects": 4}
    with pytest.raises(ValueError, match="observe_objects"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_objects=2)


def test_check_env_passes_with_it():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make("drivesim/RandomTrack-v0", observe_objects=4, randomize="full").unwrapped, skip_render_check=True)
