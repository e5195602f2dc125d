"""Traffic: the fleet's physics and behaviour, ray-box intersection, the spec's validation,
and traffic in the env (rays, collisions, info, determinism)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pymunk
import pytest

import drivesim
from drivesim import _fleet_kernels as K
from drivesim.car import Car
from drivesim.config import EnvConfigError
from drivesim.fleet import Fleet
from drivesim.tracks import TrackError, load_track
from drivesim.traffic import PRESETS, TrafficError, idm_acceleration, parse_traffic

NARROW = "scenarios/tracks/narrow.toml"


def _fleet(track, spec, start=None, **kw):
    space = pymunk.Space()
    cars = parse_traffic(spec, track, start_pose=start or track.point_at(track.length / 2, 0.0))
    fleet = Fleet(space, track, cars, **kw)
    fleet.reset()
    fleet.decide(0.05)
    return space, fleet


def _run(space, fleet, steps, others=()):
    for _ in range(steps):
        for _ in range(3):
            fleet.substep(1 / 60)
            space.step(1 / 60)
        fleet.sync()
        fleet.decide(0.05, others)
        yield


def test_fleet_car_has_the_same_tyre_model_as_the_ego_car():
    track = load_track("oval")
    rng = np.random.default_rng(0)
    controls = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(-1, 1, 400)])
    controls[:200, 1] = np.abs(controls[:200, 1])  # speed up first, then anything (skids, braking)
    space_a = pymunk.Space()
    car = Car(space_a, friction=0.8)
    car.reset(0.0, 0.0, 0.3, speed=5.0)
    space_b, fleet = _fleet(track, [{"s": 0.0, "speed": 0.0}], friction=0.8, controlled=[True])
    body = fleet.bodies[0]
    body.position, body.angle, body.velocity = (0.0, 0.0), 0.3, (5 * math.cos(0.3), 5 * math.sin(0.3))
    for steer, throttle in controls:
        car.steer_cmd, car.throttle = steer, throttle
        fleet.set_controls(0, steer, throttle)
        for _ in range(3):
            car.substep(1 / 60)
            fleet.substep(1 / 60)
            space_b.step(1 / 60)
    fleet.sync()
    x, y, ang, speed = car.read_state()
    assert abs(speed) > 1.0
    np.testing.assert_allclose([fleet.x[0], fleet.y[0], fleet.angle[0], fleet.speed[0], fleet.steer[0]],
                               [x, y, ang, speed, car.steer], rtol=0, atol=1e-6)


def test_idm_kernel_matches_the_reference_formula():
    rng = np.random.default_rng(1)
    for _ in range(200):
        v, v0, gap, dv = rng.uniform(0, 30), rng.uniform(1, 30), rng.uniform(0.1, 200), rng.uniform(-10, 10)
        T, s0, a, b = rng.uniform(0.5, 2), rng.uniform(1, 4), rng.uniform(0.5, 3), rng.uniform(1, 3)
        assert K.idm(v, v0, gap, dv, T, s0, a, b) == pytest.approx(float(idm_acceleration(v, v0, gap, dv, T, s0, a, b)))
    assert K.idm(10.0, 20.0, 1e18, 0.0, 1.5, 2.0, 1.5, 2.0) == pytest.approx(1.5 * (1 - 0.5 ** 4))  # free road
    assert K.idm(5.0, 0.0, 50.0, 0.0, 1.5, 2.0, 1.5, 2.0) == -2.0  # stopped car: brakes
    assert K.idm(20.0, 20.0, 5.0, 10.0, 1.5, 2.0, 1.5, 2.0) < -10  # closing fast on a near car: brakes hard


def test_rays_against_boxes_match_pymunk_segment_queries():
    rng = np.random.default_rng(2)
    n_box = 6
    bx, by = rng.uniform(-20, 20, n_box), rng.uniform(-20, 20, n_box)
    bang = rng.uniform(-np.pi, np.pi, n_box)
    hl, hw = rng.uniform(1, 3, n_box), rng.uniform(0.5, 1.5, n_box)
    kin = np.zeros((n_box, K.N_KIN))
    kin[:, K.Q_X], kin[:, K.Q_Y], kin[:, K.Q_ANGLE] = bx, by, bang
    dims = np.column_stack([hl, hw])
    space = pymunk.Space()
    for j in range(n_box):
        c, s = math.cos(bang[j]), math.sin(bang[j])
        pts = [(bx[j] + c * u - s * v, by[j] + s * u + c * v) for u, v in
               ((hl[j], hw[j]), (-hl[j], hw[j]), (-hl[j], -hw[j]), (hl[j], -hw[j]))]
        space.add(pymunk.Poly(space.static_body, pts, radius=0.0))
    angles = np.radians(np.linspace(-180, 180, 64, endpoint=False))
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    seen = 0
    for ox, oy, heading in [(25.0, 0.0, 0.2), (0.0, -25.0, 1.0), (-3.0, 24.0, -2.0)]:
        frac = np.ones(64)
        hit = np.full(64, -1)
        K.rays_vs_boxes(ox, oy, heading, dirs, 60.0, kin, dims, frac, hit)
        for k in range(64):
            a = heading + angles[k]
            q = space.segment_query_first((ox, oy), (ox + 60 * math.cos(a), oy + 60 * math.sin(a)), 0.0,
                                          pymunk.ShapeFilter())
            expect = q.alpha if q is not None else 1.0
            assert frac[k] == pytest.approx(expect, abs=1e-6)
            assert (hit[k] >= 0) == (q is not None)
            seen += q is not None
    assert seen > 10
    frac = np.full(64, 0.01)  # nearer walls win
    hit = np.full(64, -1)
    K.rays_vs_boxes(25.0, 0.0, 0.2, dirs, 60.0, kin, dims, frac, hit)
    assert (hit == -1).all() and (frac == 0.01).all()


@pytest.mark.parametrize("spec, key", [
    ([{"s": 10, "colour": "red"}], "traffic[0].colour"),
    ([{"s": "ten"}], "traffic[0].s"),
    ([{"offset": 1.0}], "traffic[0].s"),
    ([{"s": 10, "behaviour": "sleepy"}], "traffic[0].behaviour"),
    ([{"s": 10, "time_headway": -1.0}], "traffic[0].time_headway"),
    ([{"s": 10, "speed": 90.0}], "traffic[0].speed"),
    ([{"s": 10, "overtake": 1}], "traffic[0].overtake"),
    ([{"s": 10, "offset": 6.5}], "traffic[0].offset"),
    ([{"s": 100}, {"s": 102, "offset": 0.5}], "traffic[1]"),
    ([{"s": 0.5}], "traffic[0]"),
    (["car"], "traffic[0]"),
    (2000, "traffic"),
    (150, "traffic"),
    ("many", "traffic"),
])
def test_bad_traffic_is_refused_naming_the_key(spec, key):
    track = load_track("oval")
    with pytest.raises(TrafficError) as err:
        parse_traffic(spec, track)
    assert f": {key}" in str(err.value)


def test_bad_traffic_in_the_env_and_in_track_files(tmp_path):
    with pytest.raises(EnvConfigError) as err:
        gym.make("drivesim/Track-v0", track="oval", traffic=[{"s": 100, "min_gap": "far"}])
    assert err.value.key == "traffic" and "traffic[0].min_gap" in str(err.value)
    with pytest.raises(EnvConfigError) as err:
        gym.make("drivesim/Track-v0", traffic=True)
    assert err.value.key == "traffic"
    text = open("drivesim/track_files/oval.toml").read()
    good = tmp_path / "busy.toml"
    good.write_text(text + '\n[[traffic]]\ns = 150.0\nbehaviour = "calm"\n')
    track = load_track(str(good))
    assert len(track.traffic) == 1
    env = gym.make("drivesim/Track-v0", track=str(good))
    env.reset(seed=0)
    assert env.unwrapped.fleet.n == 1 and env.unwrapped.fleet.cars[0].preset == "calm"
    assert gym.make("drivesim/Track-v0", track=str(good), traffic=0).unwrapped.fleet is None
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[[traffic]]\ns = 150.0\nspeeed = 3.0\n')
    with pytest.raises(TrackError, match=r"bad.toml: traffic\[0\].speeed: unknown key"):
        load_track(str(bad))


def test_presets_and_per_car_parameters():
    cars = parse_traffic([{"s": 100, "behaviour": "aggressive", "time_headway": 0.5}, {"s": 300, "behaviour": "stopped"}],
                         load_track("oval"))
    assert cars[0].behaviour.time_headway == 0.5
    assert cars[0].behaviour.max_accel == PRESETS["aggressive"].max_accel
    assert cars[1].behaviour.desired_speed == 0.0 and cars[1].speed == 0.0
    assert PRESETS["calm"].time_headway > PRESETS["default"].time_headway > PRESETS["aggressive"].time_headway
    spread = parse_traffic(8, load_track("oval"))
    gaps = np.diff(sorted(c.s for c in spread))
    assert len(spread) == 8 and np.ptp(gaps) < 1.0


def test_a_car_stops_behind_a_stopped_car_on_a_narrow_track():
    track = load_track(NARROW)
    space, fleet = _fleet(track, [{"s": 10.0, "speed": 10.0}, {"s": 90.0, "behaviour": "stopped"}])
    min_gap = min(fleet.gap[0] for _ in _run(space, fleet, 500))
    assert fleet.speed[0] < 0.1 and 0.5 < fleet.gap[0] < 4.0  # stopped at about min_gap behind
    assert min_gap > 0.5 and abs(fleet.s[1] - 90.0) < 0.01  # no contact: the stopped car never moved


def test_a_car_passes_a_stopped_car_where_the_road_is_wide():
    track = load_track("oval")
    space, fleet = _fleet(track, [{"s": 10.0, "speed": 10.0}, {"s": 90.0, "behaviour": "stopped"}])
    closest = 1e9
    for _ in _run(space, fleet, 400):
        closest = min(closest, math.hypot(fleet.x[0] - fleet.x[1], fleet.y[0] - fleet.y[1]))
    assert fleet.s[0] > 200 and fleet.speed[0] > 10  # went past
    assert closest > 2.5 and abs(fleet.s[1] - 90.0) < 0.01  # side by side with room, no contact


def test_traffic_brakes_for_another_car_it_cannot_pass():
    track = load_track(NARROW)
    space, fleet = _fleet(track, [{"s": 10.0, "speed": 12.0}])
    ego_s = 80.0  # a car standing in the lane, outside the fleet (the ego car, say)
    for _ in _run(space, fleet, 400, others=((ego_s, 0.0, 0.0),)):
        pass
    assert fleet.speed[0] < 0.1 and ego_s - fleet.s[0] - 4.5 > 0.5


def _make_env(**kw):
    return gym.make("drivesim/Track-v0", track="oval", start_noise=0.0, **kw)


def test_rays_see_traffic_and_the_opt_in_hit_info():
    car = [{"s": 30.0, "behaviour": "stopped"}]
    env = _make_env(traffic=car, num_rays=17)
    obs, info = env.reset(seed=0)
    assert obs.shape == (20,) and env.observation_space.contains(obs)
    mid = 8  # straight ahead
    assert obs[mid] * 50 == pytest.approx(30.0 - 2.25, abs=0.05)
    assert info["car_gap"] == pytest.approx(30.0 - 4.5, abs=0.1) and info["car_ttc"] == math.inf
    rich = _make_env(traffic=car, num_rays=17, ray_hit_info=True)
    obs, _ = rich.reset(seed=0)
    assert obs.shape == (17 * 3 + 3,) and rich.observation_space.contains(obs)
    np.testing.assert_allclose(obs[:20], env.reset(seed=0)[0])
    kinds = obs[20:37]
    assert kinds[mid] == 1.0 and kinds[0] == pytest.approx(1 / 3)  # a car ahead, a wall to the right
    for _ in range(10):
        obs, _, _, _, info = rich.step([0.0, 1.0])
    closing = obs[37:54]
    assert closing[mid] > 0.0 and closing[0] == 0.0  # closing on the car; walls have no closing speed
    assert 0 < info["car_ttc"] < 100


def test_hitting_a_car_counts_by_kind_and_terminates():
    for terminate in (True, False):
        env = _make_env(traffic=[{"s": 25.0, "behaviour": "stopped"}], terminate_on_collision=terminate)
        env.reset(seed=0)
        for _ in range(200):
            _, reward, term, _, info = env.step([0.0, 1.0])
            if info["collisions"]:
                break
        assert info["collisions"] == 1 and info["collisions_by"] == {"wall": 0, "obstacle": 0, "car": 1,
                                                                      "off_track": 0}
        assert term == terminate and reward < 0


def test_empty_track_info_and_spaces_unchanged():
    env = _make_env()
    obs, info = env.reset(seed=0)
    assert obs.shape == (19,) and "car_gap" not in info and env.unwrapped.fleet is None
    assert info["collisions_by"] == {"wall": 0, "obstacle": 0, "car": 0, "off_track": 0}


_SCRIPT = textwrap.dedent("""
    import hashlib, json, sys
    import gymnasium as gym, numpy as np, drivesim
    env = gym.make("drivesim/RandomTrack-v0", traffic=6)
    h = hashlib.sha256()
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(0)
    for i in range(300):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2) * [0.3, 1.0])
        h.update(obs.tobytes()); h.update(np.float64(r).tobytes())
        h.update(env.unwrapped.fleet.x.tobytes())
        if term or trunc:
            obs, _ = env.reset()
    print(json.dumps(h.hexdigest()))
""")


def test_same_seed_same_trajectory_with_traffic_in_another_process():
    out = [subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, check=True).stdout
           for _ in range(2)]
    assert json.loads(out[0]) == json.loads(out[1])


def test_reset_with_the_same_seed_repeats_with_traffic():
    env = gym.make("drivesim/Track-v0", track="oval", traffic=8, terminate_on_collision=False)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=3)
        trace = [obs]
        for _ in range(150):  # into the wall and along it: contacts too
            obs, *_ = env.step([0.05, 0.8])
            trace.append(obs)
        trace.append(env.unwrapped.fleet.x.copy())
        runs.append(np.concatenate(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert drivesim.DriveEnv  # the public class is still exported


@pytest.mark.parametrize("view", ["track", "chase"])
def test_traffic_is_drawn_in_both_views(view):
    from drivesim.render import TRAFFIC, TRAFFIC_STOPPED

    frames = {}
    for spec in ([], [{"s": 15.0}, {"s": 30.0, "behaviour": "stopped", "offset": 3.0}]):
        env = _make_env(traffic=spec, render_mode="rgb_array", render_view=view)
        env.reset(seed=0)
        frames[len(spec)] = env.render()
    for colour in (TRAFFIC, TRAFFIC_STOPPED):
        assert not (frames[0] == colour).all(axis=2).any()
        assert (frames[2] == colour).all(axis=2).sum() >= 4


def test_actor_states_feed_the_scenarios_time_to_collision():
    import scenarios
    from scenarios.runner import run_scenario

    env = _make_env(traffic=[{"s": 40.0, "behaviour": "stopped"}])
    env.reset(seed=0)
    rows = env.unwrapped.actor_states()
    x, y, h = env.unwrapped.track.point_at(40.0)
    np.testing.assert_allclose(rows, [[x, y, h, 0.0, 0.0, 4.5, 1.8]], atol=1e-6)
    assert not hasattr(_make_env().unwrapped, "actor_states")  # no moving actors without traffic
    run = run_scenario(scenarios.get_scenario("traffic-stopped-bend"), 0, "reference")
    assert run.status == "pass" and 0.0 < run.metrics["min_ttc"] < 5.0  # it closes on the stopped car
