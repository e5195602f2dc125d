"""The reference driver laps every shipped track (and random ones) without touching a wall."""

import gymnasium as gym
import numpy as np
import pytest

import drivesim


def lap(env_id="drivesim/Track-v0", seed=0, **kwargs):
    env = gym.make(env_id, max_steps=6000, **kwargs)
    driver = drivesim.ReferenceDriver(env)
    obs, info = env.reset(seed=seed)
    driver.reset()
    min_clear = info["clearance"]
    while True:
        action = driver(obs)
        assert action.shape == (2,) and action.dtype == np.float32 and env.action_space.contains(action)
        obs, r, term, trunc, info = env.step(action)
        min_clear = min(min_clear, info["clearance"])
        if info["laps"] >= 1 or term or trunc:
            return env, info, min_clear


@pytest.mark.parametrize("track", drivesim.list_tracks())
def test_reference_driver_laps_every_shipped_track_cleanly(track):
    env, info, min_clear = lap(track=track)
    assert info["laps"] == 1, info
    assert info["collisions"] == 0 and min_clear > 0.1
    t = info["lap_times"][0]
    avg = env.unwrapped.track.length / t
    assert 10.0 < avg < 40.0  # m/s: a real lap, not a crawl


def test_reference_driver_laps_random_tracks_and_wet_ones():
    for seed in (1_000_001, 1_000_002, 1_000_003):
        _, info, _ = lap(track=f"random:{seed}")
        assert info["laps"] == 1 and info["collisions"] == 0
    _, info, _ = lap("drivesim/RandomTrack-v0", seed=4)
    assert info["laps"] == 1 and info["collisions"] == 0
    _, dry, _ = lap(track="hairpins")
    _, wet, _ = lap(track="hairpins", friction=0.6)
    _, ice, _ = lap(track="oval", friction=0.2)
    assert wet["laps"] == 1 and wet["collisions"] == 0
    assert ice["laps"] == 1 and ice["collisions"] == 0
    assert wet["lap_times"][0] > dry["lap_times"][0]


def test_reference_driver_with_a_larger_share_of_grip_laps_faster_and_still_cleanly():
    """``lat_accel`` and ``brake_accel`` (``drivesim train --imitate-pace``): labels faster than the driver
    that lap times are judged against, for a student that laps slower than its labels."""
    def lap_time(track, **pace):
        env = gym.make("drivesim/Track-v0", track=track, max_steps=6000)
        driver = drivesim.ReferenceDriver(env, **pace)
        obs, info = env.reset(seed=0)
        while not (info.get("laps", 0) >= 1):
            obs, _, term, trunc, info = env.step(driver(obs))
            assert not (term or trunc), info
        assert info["collisions"] == 0
        return info["lap_times"][0]

    for track in ("hairpins", "random:1000001"):
        usual, fast = lap_time(track), lap_time(track, lat_accel=0.8, brake_accel=0.6)
        assert fast < 0.99 * usual, (track, usual, fast)
    env = gym.make("drivesim/Track-v0", track="oval")
    for bad in ({"lat_accel": 0.0}, {"brake_accel": 1.5}, {"lat_accel": "0.8"}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))}.*share of the grip budget"):
            drivesim.ReferenceDriver(env, **bad)


def test_reference_driver_steers_around_an_obstacle_on_the_centreline():
    env, info, _ = lap(track="oval", start_noise=0.0, obstacles=[{"s": 60.0, "offset": 0.5, "length": 3.0, "width": 3.0}])
    assert info["laps"] == 1 and info["collisions"] == 0


def test_reference_driver_follows_a_new_track_after_reset():
    env = gym.make("drivesim/RandomTrack-v0")
    driver = drivesim.ReferenceDriver(env)
    for seed in (10, 11):
        obs, _ = env.reset(seed=seed)
        driver.reset()
        for _ in range(300):
            obs, _, term, _, info = env.step(driver(obs))
            assert not term
        assert info["progress"] > 100.0


def test_reference_driver_recovers_when_reset_is_forgotten():
    env = gym.make("drivesim/Track-v0", track="hairpins")
    driver = drivesim.ReferenceDriver(env)
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, *_ = env.step(driver(obs))
    obs, _ = env.reset(seed=1)  # and no driver.reset()
    for _ in range(400):
        obs, _, term, _, info = env.step(driver(obs))
        assert not term
    assert info["progress"] > 150.0


def _closest_pass(driver_kwargs, scenario="traffic-stopped-bend"):
    from scenarios.registry import make

    env = make(scenario)
    driver = drivesim.ReferenceDriver(env, **driver_kwargs)
    obs, info = env.reset(seed=0)
    gap = np.inf
    while True:
        obs, _, term, trunc, info = env.step(driver(obs))
        if info.get("car_gap") is not None:
            gap = min(gap, info["car_gap"])
        if info["laps"] >= 1 or term or trunc:
            return info, gap


def test_reference_driver_margins_widen_its_gap_to_a_car_it_passes_and_bad_ones_are_refused():
    """``pass_gap`` (and ``obstacle_margin``): the gaps its plan keeps, for labels wider than it drives."""
    usual, usual_gap = _closest_pass({})
    wide, wide_gap = _closest_pass({"pass_gap": 2.4})
    assert usual["laps"] == wide["laps"] == 1 and usual["collisions"] == wide["collisions"] == 0
    assert wide_gap > usual_gap + 0.5, (usual_gap, wide_gap)
    env = gym.make("drivesim/Track-v0", track="oval")
    for bad in ({"pass_gap": -1.0}, {"obstacle_margin": float("nan")}, {"obstacle_margin": "2"}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            drivesim.ReferenceDriver(env, **bad)


#: a 1 m box 0.3 m right of the oval's centreline, 40 m from the start: room on both sides, more on the left
BOX_RIGHT_OF_CENTRE = {"s": 40.0, "offset": -0.3, "length": 1.0, "width": 1.0}


def _lateral_beside(s_beside, driver_kwargs, **env_kwargs):
    """Where the reference driver (``driver_kwargs``) is across the oval's road (+ left), on average,
    within 1 m of ``s_beside`` m from the start (beside a box or a car there), with ``env_kwargs``;
    and the lap's info."""
    env = gym.make("drivesim/Track-v0", track="oval", start_noise=0.0, **env_kwargs)
    driver = drivesim.ReferenceDriver(env, **driver_kwargs)
    obs, info = env.reset(seed=0)
    driver.reset()
    track = env.unwrapped.track
    beside = []
    while True:
        obs, _, term, trunc, info = env.step(driver(obs))
        state = env.unwrapped.car_state
        _, s, lateral = track.project(state["x"], state["y"])
        if abs(s - s_beside) < 1.0:
            beside.append(lateral)
        if info["laps"] >= 1 or term or trunc:
            return float(np.mean(beside)), info


def _side_passed(box_side, start_y):
    """Beside a 1 m box just right of the oval's centreline, starting ``start_y`` m left of it."""
    return _lateral_beside(40.0, {"box_side": box_side}, start=[0.0, start_y, 0.0], obstacles=[BOX_RIGHT_OF_CENTRE])


def test_reference_driver_keeps_to_the_side_of_a_box_the_car_is_on_with_box_side_keep():
    """``box_side="room"`` passes a box just right of centre on the left, the side with more room,
    from wherever the car comes; ``"keep"`` passes it on the side the car is on, when both fit."""
    room_left, room_info = _side_passed("room", -1.5)
    keep_right, keep_info = _side_passed("keep", -1.5)
    keep_left, keep_left_info = _side_passed("keep", 1.5)
    for info in (room_info, keep_info, keep_left_info):
        assert info["laps"] == 1 and info["collisions"] == 0, info
    assert room_left > 1.0 and keep_left > 1.0, (room_left, keep_left)
    assert keep_right < -1.5, keep_right
    with pytest.raises(ValueError, match="box_side"):
        drivesim.ReferenceDriver(gym.make("drivesim/Track-v0", track="oval"), box_side="nearest")


def _side_passed_car(pass_side, car_offset):
    """Beside a car stopped ``car_offset`` m left of the oval's centreline, 120 m from the start."""
    return _lateral_beside(120.0, {"pass_side": pass_side},
                           traffic=[{"s": 120.0, "offset": car_offset, "behaviour": "stopped"}])


def test_reference_driver_passes_a_car_on_the_left_with_pass_side_left():
    """``pass_side="near"`` passes a car stopped just left of centre on the right, the side nearer
    the car coming along the centreline; ``"left"`` passes it on the left, and passes on the right
    only a car so far left that the right is LEFT_BIAS m nearer; both pass a car right of centre
    on the left."""
    from drivesim.driver import LEFT_BIAS

    far_left = LEFT_BIAS  # the right's candidate is 2 * far_left nearer than the left's: past the bias
    cases = {("near", 0.5): "right", ("left", 0.5): "left", ("near", -0.5): "left", ("left", -0.5): "left",
             ("left", far_left): "right"}
    for (side, off), expected in cases.items():
        lateral, info = _side_passed_car(side, off)
        assert info["laps"] == 1 and info["collisions"] == 0, (side, off, info)
        assert (lateral > off + 2.5) if expected == "left" else (lateral < off - 2.5), (side, off, lateral)
    with pytest.raises(ValueError, match="pass_side.*'near', 'left'"):
        drivesim.ReferenceDriver(gym.make("drivesim/Track-v0", track="oval"), pass_side="right")


def _beside_after_handover(pass_line):
    """A car stopped 0.5 m left of the oval's centreline at s = 120 m. A reference driver with
    ``pass_side="left"`` drives to s = 90 m (it moves out to pass on the left); the driver under test
    (``pass_side="near"``, ``pass_line``) labels every state on the way, as a DAgger expert does, and
    drives from there. Where it is across the road beside the car, and the lap's info."""
    env = gym.make("drivesim/Track-v0", track="oval", start_noise=0.0,
                   traffic=[{"s": 120.0, "offset": 0.5, "behaviour": "stopped"}])
    first = drivesim.ReferenceDriver(env, pass_side="left")
    tested = drivesim.ReferenceDriver(env, pass_side="near", pass_line=pass_line)
    obs, info = env.reset(seed=0)
    first.reset()
    tested.reset()
    track = env.unwrapped.track
    beside, s = [], 0.0
    while True:
        label = tested(obs)  # chose the right when the car came into view: from the centreline, the nearer side
        action = first(obs) if s < 90.0 else label
        obs, _, term, trunc, info = env.step(action)
        state = env.unwrapped.car_state
        _, s, lateral = track.project(state["x"], state["y"])
        if abs(s - 120.0) < 1.0:
            beside.append(lateral)
        if info["laps"] >= 1 or term or trunc:
            return float(np.mean(beside)) if beside else None, info


def test_reference_driver_with_pass_line_tracking_chooses_the_side_from_where_the_car_is_now():
    """Handed a car already out on the left of a stopped car, a driver that chose the right when the
    car came into view turns back across to the right with ``pass_line="fixed"`` (its label there
    depends on a past the state does not show); with ``"tracking"`` (and ``"memoryless"``) it passes on
    the left, the side nearer where the car is now, as a driver that saw only this state would."""
    fixed, fixed_info = _beside_after_handover("fixed")
    tracking, tracking_info = _beside_after_handover("tracking")
    memoryless, memoryless_info = _beside_after_handover("memoryless")
    for info in (fixed_info, tracking_info, memoryless_info):
        assert info["laps"] == 1 and info["collisions"] == 0, info
    assert tracking > 0.5 + 2.5 and memoryless > 0.5 + 2.5, (tracking, memoryless)
    assert fixed < 0.5 - 2.0, fixed  # back across to the right of the car
    with pytest.raises(ValueError, match="pass_line.*'fixed', 'tracking', 'memoryless'"):
        drivesim.ReferenceDriver(gym.make("drivesim/Track-v0", track="oval"), pass_line="now")


def _labels_with_and_without_a_past(pass_line):
    """Behind and beside a car stopped 0.5 m left of the oval's centreline (the reference drives,
    ``pass_line``): at every 10th step from s = 40 m to 140 m, its label, and the label of a driver
    that sees this state first (made and reset there)."""
    env = gym.make("drivesim/Track-v0", track="oval", start_noise=0.0,
                   traffic=[{"s": 120.0, "offset": 0.5, "behaviour": "stopped"}])
    driver = drivesim.ReferenceDriver(env, pass_line=pass_line)
    obs, _ = env.reset(seed=0)
    driver.reset()
    pairs, s, step = [], 0.0, 0
    while s < 140.0:
        label = driver(obs)
        if s > 40.0 and step % 10 == 0:
            fresh = drivesim.ReferenceDriver(env, pass_line=pass_line)
            fresh.reset()
            pairs.append((label, fresh(obs)))
        obs, _, term, trunc, _ = env.step(label)
        assert not (term or trunc)
        state = env.unwrapped.car_state
        _, s, _ = env.unwrapped.track.project(state["x"], state["y"])
        step += 1
    return pairs


def test_reference_driver_with_pass_line_memoryless_labels_a_state_alike_whatever_came_before():
    """``pass_line="memoryless"``: the label of a state is the same from a driver that has driven up
    to it and from one that sees it first, so DAgger's labels are a function of the state; with
    ``"fixed"`` the pass begun earlier (and how far across it has moved) is part of the label."""
    memoryless = _labels_with_and_without_a_past("memoryless")
    fixed = _labels_with_and_without_a_past("fixed")
    assert len(memoryless) > 5 and len(fixed) > 5
    for kept, fresh in memoryless:
        np.testing.assert_allclose(kept, fresh, atol=1e-6)
    assert max(abs(float(kept[0] - fresh[0])) for kept, fresh in fixed) > 0.05


def _line_beside_box(box_line, box_offset):
    """Beside a 1 m box ``box_offset`` m left of the oval's centreline, 40 m from the start."""
    return _lateral_beside(40.0, {"box_line": box_line},
                           obstacles=[{"s": 40.0, "offset": box_offset, "length": 1.0, "width": 1.0}])


def test_reference_driver_box_line_margin_moves_its_path_as_far_as_the_box_comes_in():
    """A box whose inner edge is 0.6 m inside the path's margin (car half-width + obstacle_margin,
    2.4 m): "gap" moves the path to the middle of the gap on the far side, "margin" 0.6 m; a box
    0.1 m further out than that moves neither."""
    gap, gap_info = _line_beside_box("gap", 2.3)
    margin, margin_info = _line_beside_box("margin", 2.3)
    clear_gap, _ = _line_beside_box("gap", 3.0)
    clear_margin, clear_info = _line_beside_box("margin", 3.0)
    for info in (gap_info, margin_info, clear_info):
        assert info["laps"] == 1 and info["collisions"] == 0, info
    assert gap < -2.0 and -1.0 < margin < -0.3, (gap, margin)
    assert abs(clear_gap) < 0.3 and abs(clear_margin) < 0.3, (clear_gap, clear_margin)
    with pytest.raises(ValueError, match="box_line.*'gap', 'margin'"):
        drivesim.ReferenceDriver(gym.make("drivesim/Track-v0", track="oval"), box_line="middle")


def test_reference_driver_box_side_keep_chooses_again_each_episode():
    """The sides chosen in one episode do not carry over to the next (its start differs)."""
    env = gym.make("drivesim/Track-v0", track="oval", start_noise=4.0, obstacles=[BOX_RIGHT_OF_CENTRE])
    driver = drivesim.ReferenceDriver(env, box_side="keep")
    track = env.unwrapped.track
    sides = {}
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        driver.reset()
        state = env.unwrapped.car_state
        start_lateral = track.project(state["x"], state["y"])[2]
        for _ in range(200):  # past the box
            obs, _, term, _, info = env.step(driver(obs))
            state = env.unwrapped.car_state
            _, s, lateral = track.project(state["x"], state["y"])
            if 39.0 < s < 41.0:
                sides[seed] = (start_lateral > -0.3, lateral > -0.3)
            assert not term and info["collisions"] == 0
    assert {start for start, _ in sides.values()} == {False, True}  # both sides occur
    assert all(start == passed for start, passed in sides.values()), sides


def _hazard_stretches(driver, env, seed=0):
    """Where along the lap (progress, m) the driver's ``hazard`` was set, and the lap's info."""
    obs, info = env.reset(seed=seed)
    driver.reset()
    flagged = []
    while True:
        action = driver(obs)
        if driver.hazard:
            flagged.append(info["progress"])
        obs, _, term, trunc, info = env.step(action)
        if info["laps"] >= 1 or term or trunc:
            return np.array(flagged), info


def test_reference_driver_hazard_marks_the_stretches_where_a_box_or_a_car_shapes_its_action():
    """``hazard``: never on an empty oval; from some tens of metres before a box on the path to
    past it, and nowhere else; behind and beside the stopped car of ``traffic-stopped-bend``
    (at 180 m). ``ExpertLabels`` gives it with each label."""
    from scenarios.registry import make
    from drivesim.driver import ExpertLabels, HAZARD_KEY

    plain = gym.make("drivesim/Track-v0", track="oval", start_noise=0.0, max_steps=3000)
    flagged, info = _hazard_stretches(drivesim.ReferenceDriver(plain), plain)
    assert info["laps"] == 1 and len(flagged) == 0
    boxed = gym.make("drivesim/Track-v0", track="oval", start_noise=0.0, max_steps=3000,
                     obstacles=[{"s": 200.0, "offset": 0.0, "length": 1.0, "width": 1.0}])
    flagged, info = _hazard_stretches(drivesim.ReferenceDriver(boxed), boxed)
    assert info["laps"] == 1 and info["collisions"] == 0
    assert 140.0 < flagged.min() < 180.0 and 200.0 < flagged.max() < 260.0, (flagged.min(), flagged.max())
    env = make("traffic-stopped-bend")
    flagged, info = _hazard_stretches(drivesim.ReferenceDriver(env), env)
    assert info["laps"] == 1 and info["collisions"] == 0
    assert flagged.min() < 120.0 and np.all(flagged < 260.0) and np.any((flagged > 170) & (flagged < 190))
    labelled = ExpertLabels(make("traffic-stopped-bend"))
    _, info = labelled.reset(seed=0)
    seen = [info[HAZARD_KEY]]
    for _ in range(300):
        _, _, term, trunc, info = labelled.step(info["expert_action"])
        seen.append(info[HAZARD_KEY])
    assert not seen[0] and any(seen) and all(isinstance(h, bool) for h in seen)


def test_observe_pass_plan_reads_the_memoryless_pass_a_reference_with_its_options_steers_for():
    """``observe_pass_plan``: one reading appended, how far across the memoryless reference (with
    ``PASS_PLAN_DRIVER``'s options) would move to pass the car ahead / 10 m. It is 0 far behind the
    stopped car, moves left as the car closes in (the car sits 0.5 m left of the centreline: passing
    on the left), equals the shift a labelling driver steers for at every step, and changes nothing
    else in the observation, the reward or the trajectory. Without traffic it reads 0."""
    from drivesim.env import PASS_PLAN_DRIVER, PASS_SHIFT_SCALE

    kwargs = dict(track="oval", start_noise=0.0, traffic=[{"s": 120.0, "offset": 0.5, "behaviour": "stopped"}])
    plain = gym.make("drivesim/Track-v0", **kwargs)
    planned = gym.make("drivesim/Track-v0", observe_pass_plan=True, **kwargs)
    assert planned.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    assert planned.observation_space.low[-1] == -1.0
    labeller = drivesim.ReferenceDriver(planned, **PASS_PLAN_DRIVER)
    o1, _ = plain.reset(seed=0)
    o2, _ = planned.reset(seed=0)
    labeller.reset()
    readings = []
    for _ in range(300):
        action = labeller(o2)
        assert o2[-1] == pytest.approx(labeller._traffic.shift / PASS_SHIFT_SCALE, abs=1e-6)
        assert np.array_equal(o1, o2[:-1]) and planned.observation_space.contains(o2)
        readings.append(float(o2[-1]))
        (o1, r1, *_), (o2, r2, *_) = plain.step(action), planned.step(action)
        assert r1 == r2
    assert readings[0] == 0.0 and max(readings) > 0.2  # to the left of the car, metres across
    bare = gym.make("drivesim/Track-v0", track="oval", observe_pass_plan=True)
    obs, _ = bare.reset(seed=0)
    assert obs[-1] == 0.0 and bare.step(np.array([0.0, 1.0], np.float32))[0][-1] == 0.0
    with pytest.raises(ValueError, match="observe_pass_plan"):
        drivesim.parallel_env(num_cars=2, track="oval", observe_pass_plan=True)


def _mixed_lap(car_braking):
    """The lap's info of the memoryless reference (left side, box margin) on ``traffic-generated-mixed`` seed 0."""
    from scenarios.registry import get_scenario, make

    env = make(get_scenario("traffic-generated-mixed"))
    driver = drivesim.ReferenceDriver(env, pass_side="left", box_line="margin", pass_line="memoryless",
                                      car_braking=car_braking)
    obs, info = env.reset(seed=0)
    driver.reset()
    for _ in range(4000):
        obs, _, term, trunc, info = env.step(driver(obs))
        if info["laps"] >= 1 or term or trunc:
            break
    return info


def test_reference_driver_with_car_braking_held_brakes_for_a_car_no_harder_than_for_a_corner():
    """``car_braking="held"``: behind a car, the IDM's braking is held to ``brake_accel``'s share of the
    grip. On ``traffic-generated-mixed`` the memoryless pass drops in behind a slower car in a bend at
    26 m/s: braking at full there spins the car into the wall; held, it laps without a collision."""
    idm = _mixed_lap("idm")
    held = _mixed_lap("held")
    assert idm["laps"] == 0 and idm["collisions"] >= 1, idm
    assert held["laps"] == 1 and held["collisions"] == 0, held
    with pytest.raises(ValueError, match="car_braking.*'idm', 'held'"):
        drivesim.ReferenceDriver(gym.make("drivesim/Track-v0", track="oval"), car_braking="hard")
