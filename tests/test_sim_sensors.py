"""Ray sensors against walls, obstacles and cars at known distances."""

import math

import numpy as np
import pymunk
import pytest

from drivesim import DriveEnv
from drivesim.car import CAT_WALL, Car
from drivesim.sensors import RaySensor


def wall_space(x_wall=10.0):
    space = pymunk.Space()
    seg = pymunk.Segment(space.static_body, (x_wall, -100), (x_wall, 100), 0.0)
    seg.filter = pymunk.ShapeFilter(categories=CAT_WALL)
    space.add(seg)
    return space


def test_ray_angles_cover_the_field_of_view():
    s = RaySensor(pymunk.Space(), num_rays=5, fov=180.0)
    assert np.degrees(s.angles) == pytest.approx([-90, -45, 0, 45, 90])
    s = RaySensor(pymunk.Space(), num_rays=4, fov=360.0)
    assert np.degrees(s.angles) == pytest.approx([-135, -45, 45, 135])


def test_rays_measure_a_wall_at_a_known_distance():
    space = wall_space(10.0)
    s = RaySensor(space, num_rays=5, fov=180.0, ray_range=30.0)
    d = s.cast(0.0, 0.0, 0.0)
    assert d[2] == pytest.approx(10.0)
    assert d[1] == pytest.approx(10.0 * math.sqrt(2)) and d[3] == pytest.approx(10.0 * math.sqrt(2))
    assert d[0] == pytest.approx(30.0) and d[4] == pytest.approx(30.0)  # nothing there: max range
    # rotate the car: the wall is now on its right
    d = s.cast(0.0, 0.0, math.pi / 2)
    assert d[0] == pytest.approx(10.0)
    # out of range
    assert RaySensor(space, 1, 10.0, ray_range=8.0).cast(0.0, 0.0, 0.0) == [pytest.approx(8.0)]


def test_rays_ignore_the_own_car_and_see_other_cars():
    space = wall_space(40.0)
    me = Car(space, group=1)
    me.reset(0.0, 0.0, 0.0)
    other = Car(space, group=2)
    other.reset(15.0, 0.0, 0.0)
    s = RaySensor(space, 1, 10.0, ray_range=50.0, group=1)
    assert s.cast(0.0, 0.0, 0.0)[0] == pytest.approx(15.0 - 2.25)
    space.remove(other.body, other.shape)
    assert s.cast(0.0, 0.0, 0.0)[0] == pytest.approx(40.0)


def test_env_rays_read_the_track_edges_and_obstacles():
    env = DriveEnv(track="oval", num_rays=3, fov=180.0, ray_range=50.0, start_noise=0.0)
    obs, info = env.reset(seed=0)
    # at (0, 0) facing +x on a 14 m-wide straight: walls 7 m either side, nothing ahead
    assert obs[:3] * 50.0 == pytest.approx([7.0, 50.0, 7.0], abs=1e-4)
    assert info["clearance"] == pytest.approx(7.0 - 0.9, abs=0.05)
    env = DriveEnv(track="oval", num_rays=3, fov=180.0, ray_range=50.0, start_noise=0.0,
                   obstacles=[{"x": 20.0, "y": 0.0, "length": 2.0, "width": 2.0}])
    obs, _ = env.reset(seed=0)
    assert obs[1] * 50.0 == pytest.approx(19.0, abs=1e-4)
    # observation tail: speed, steering, heading relative to the track
    assert obs[3:] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    env = DriveEnv(track="oval", start=(0.0, 0.0, 30.0), start_noise=0.0)
    obs, _ = env.reset(seed=0)
    assert obs[-1] == pytest.approx(30.0 / 180.0, abs=1e-3)


def test_forward_rays_pack_ahead_and_see_a_box_the_even_ones_miss():
    from drivesim.sensors import FORWARD_SPACING, ray_angles

    even, ahead = ray_angles(64, 240.0), ray_angles(64, 240.0, "forward")
    assert ahead[0] == pytest.approx(even[0]) and ahead[-1] == pytest.approx(even[-1])  # the same field of view
    assert np.all(np.diff(ahead) > 0) and ahead == pytest.approx(-ahead[::-1])  # right to left, symmetric
    gaps, even_gap = np.diff(ahead), np.diff(even).mean()
    assert gaps.min() == pytest.approx(FORWARD_SPACING * even_gap, rel=0.05)  # packed ahead ...
    assert gaps.max() > 2 * even_gap  # ... sparser at the edges
    all_round = ray_angles(8, 360.0, "forward")
    assert np.degrees(all_round[-1] - all_round[0]) < 360.0  # no repeated rear ray
    with pytest.raises(ValueError, match="ray layout 'fan': unknown"):
        ray_angles(8, 180.0, "fan")
    # a 1 m box 35 m dead ahead: between the two middle rays of 64 even ones (1.2 m either side there)
    box = [{"x": 35.0, "y": 0.0, "length": 1.0, "width": 1.0}]
    seen = {}
    for layout in ("uniform", "forward"):
        env = DriveEnv(track="oval", num_rays=64, fov=240.0, start_noise=0.0, obstacles=box, ray_layout=layout)
        obs, _ = env.reset(seed=0)
        seen[layout] = float(obs[30:34].min() * 50.0)  # the 4 rays nearest dead ahead
    assert seen["forward"] == pytest.approx(34.5, abs=0.1)
    assert seen["uniform"] > 45.0  # nothing there: the box is missed


def test_a_bad_ray_layout_is_refused_by_name():
    from drivesim.config import EnvConfigError

    with pytest.raises(EnvConfigError) as info:
        DriveEnv(track="oval", ray_layout="fan")
    assert info.value.key == "ray_layout"
