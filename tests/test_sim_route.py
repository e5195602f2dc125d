"""``observe_route``: the road ahead as a navigation map gives it (:mod:`drivesim.route`)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim import observation_settings
from drivesim.polyline import smoothed_curvature
from drivesim.route import CURVATURE_SCALE, ROUTE_DIMS, ROUTE_EDGES, RoutePreview
from drivesim.tracks import Track, generate_track


def _circle(radius: float, clockwise: bool = False) -> Track:
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    pts = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    return Track.from_points(f"circle-{radius}", 10.0, pts[::-1] if clockwise else pts)


@pytest.mark.parametrize("clockwise", [False, True])
def test_on_a_circle_every_band_reads_its_curvature_with_the_turns_sign(clockwise):
    env = gym.make("drivesim/Track-v0", track=_circle(60.0, clockwise), observe_route=True)
    obs, _ = env.reset(seed=0)
    bends = obs[-ROUTE_DIMS + 1:]
    expected = (-1 if clockwise else 1) * CURVATURE_SCALE / 60.0
    assert bends == pytest.approx(np.full(ROUTE_DIMS - 1, expected), abs=0.01)
    sim = env.unwrapped
    x, y = sim.car.body.position
    assert obs[-ROUTE_DIMS] == pytest.approx(sim.track.project(x, y)[2] / sim.track.half_width, abs=1e-4)
    assert abs(obs[-ROUTE_DIMS]) < 0.05  # the start is on the centreline


def _brute_force(track: Track, s: float) -> np.ndarray:
    """Each band's sharpest smoothed vertex curvature, by walking every vertex (with wrap)."""
    k = np.clip(smoothed_curvature(track.centerline) * CURVATURE_SCALE, -1, 1)
    s0, L = track.cum_s[:-1], track.length
    out = []
    for a, b in zip(ROUTE_EDGES[:-1], ROUTE_EDGES[1:]):
        ahead = (s0 - s) % L  # each vertex's distance ahead of the car
        inside = [i for i in range(len(s0)) if a <= ahead[i] < b or (ahead[i] + L < b and ahead[i] + L >= a)]
        if not inside:  # a band shorter than the vertex spacing: the first vertex past its start
            inside = [int(np.argmin((ahead - a) % L))]
        out.append(max((k[i] for i in inside), key=abs))
    return np.array(out)


def test_the_bands_match_a_walk_over_every_vertex_across_the_start_line():
    track = generate_track(7)
    route = RoutePreview(track)
    for s in [0.0, 3.3, track.length / 2, track.length - 120.0, track.length - 1.0]:
        seg = int(np.searchsorted(track.cum_s, s, side="right") - 1)
        got = route.readings(seg, s, *track.point_at(s)[:2])
        assert got[1:] == pytest.approx(_brute_force(track, s), abs=1e-6), s


def test_the_lateral_offset_reads_left_positive_in_half_widths():
    track = _circle(80.0)
    route = RoutePreview(track)
    x, y, h = track.point_at(40.0)
    nx, ny = -math.sin(h), math.cos(h)
    seg = int(np.searchsorted(track.cum_s, 40.0, side="right") - 1)
    assert route.readings(seg, 40.0, x + 2.5 * nx, y + 2.5 * ny)[0] == pytest.approx(2.5 / track.half_width, abs=0.01)
    assert route.readings(seg, 40.0, x - 2.5 * nx, y - 2.5 * ny)[0] == pytest.approx(-2.5 / track.half_width, abs=0.01)
    assert route.readings(seg, 40.0, x + 50 * nx, y + 50 * ny)[0] == 1.0  # clipped


def test_it_sees_a_hairpin_beyond_the_rays_and_changes_nothing_else():
    plain = gym.make("drivesim/Track-v0", track="hairpins")
    rich = gym.make("drivesim/Track-v0", track="hairpins", observe_route=True)
    assert rich.observation_space.shape == (plain.observation_space.shape[0] + ROUTE_DIMS,)
    o1, _ = plain.reset(seed=0)
    o2, _ = rich.reset(seed=0)
    assert np.array_equal(o1, o2[:-ROUTE_DIMS])
    driver = drivesim.ReferenceDriver(rich)
    driver.reset()
    sharpest_far = 0.0
    for _ in range(300):
        action = driver(o2)
        s1, s2 = plain.step(action), rich.step(action)
        o2 = s2[0]
        assert np.array_equal(s1[0], o2[:-ROUTE_DIMS]) and s1[1:4] == s2[1:4]  # the same world
        assert rich.observation_space.contains(o2)
        sharpest_far = max(sharpest_far, float(np.abs(o2[-3:]).max()))  # the bands from 100 to 200 m
    assert sharpest_far == 1.0  # a hairpin (7.5 m radius) read 100-200 m before the car is there


def test_it_is_an_observation_setting_that_multicar_refuses():
    assert observation_settings({"observe_route": True, "num_rays": 16}) == {"observe_route": True, "num_rays": 16}
    with pytest.raises(ValueError, match="observe_route"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_route=True)


def test_check_env_passes_with_it():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make("drivesim/RandomTrack-v0", observe_route=True, randomize="full").unwrapped, skip_render_check=True)
