"""Domain randomisation (``randomize=``): presets, tables, reproducible draws, what info reports."""

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim.polyline import smoothed_curvature
from drivesim.randomize import PASSING_LANE, PRESETS, Randomization
from drivesim.tracks import generate_track

from test_sim_env import rollout_digest


def test_presets_parse_and_none_draws_nothing():
    assert not Randomization.parse("none").active and not Randomization.parse({}).active
    mild, full = Randomization.parse("mild"), Randomization.parse("full")
    assert mild.active and full.active
    # full is the wider of the two on every key it shares with mild
    for key in ("width_scale", "friction", "sensor_noise", "sensor_dropout", "action_delay", "obstacles", "traffic"):
        (mlo, mhi), (flo, fhi) = getattr(mild, key), getattr(full, key)
        assert flo <= mlo and fhi >= mhi, key
    custom = Randomization.parse({"base": "mild", "friction": [0.2, 0.4], "obstacles": 3})
    assert custom.friction == (0.2, 0.4) and custom.obstacles == (3, 3) and custom.sensor_noise == mild.sensor_noise
    assert Randomization.parse(custom.to_table()) == Randomization.parse({**custom.to_table()})


@pytest.mark.parametrize("table, key, words", [
    ({"fricton": [0.5, 1.0]}, "fricton", "unknown key"),
    ({"friction": "wet"}, "friction", "must be a number or [low, high]"),
    ({"friction": [0.5, 1.0, 2.0]}, "friction", "must be a number or [low, high]"),
    ({"friction": [1.0, 0.5]}, "friction", "low must be <= high"),
    ({"friction": [0.0, 0.5]}, "friction", "must lie in (0, 2]"),
    ({"sensor_dropout": [0.0, 1.5]}, "sensor_dropout", "must lie in [0, 1]"),
    ({"sensor_noise": [-0.1, 0.1]}, "sensor_noise", "must lie in [0, 5]"),
    ({"action_delay": [0, 1.5]}, "action_delay", "whole numbers"),
    ({"obstacles": [True, 2]}, "obstacles", "must be a number or [low, high]"),
    ({"width_scale": [0.5, 2.2]}, "width_scale", "must lie in (0, 2]"),
    ({"traffic": [0, 100]}, "traffic", "must lie in [0, 32]"),
    ({"traffic_behaviour": {"reckless": 1.0}}, "traffic_behaviour", "unknown behaviour 'reckless'"),
    ({"traffic_behaviour": {"calm": 0, "aggressive": 0}}, "traffic_behaviour", "must not all be 0"),
    ({"traffic_behaviour": {"calm": -1}}, "traffic_behaviour", "must be a number >= 0"),
    ({"base": "wild"}, "base", "must be one of"),
])
def test_bad_tables_are_refused_naming_the_key(table, key, words):
    with pytest.raises(ValueError) as err:
        gym.make("drivesim/RandomTrack-v0", randomize=table)
    assert f"randomize.{key}" in str(err.value) and words in str(err.value)


@pytest.mark.parametrize("value", ["wild", 3, ["mild"]])
def test_bad_randomize_values_are_refused(value):
    with pytest.raises(ValueError, match="randomize"):
        gym.make("drivesim/Track-v0", randomize=value)


def test_a_setting_randomised_and_given_as_a_keyword_is_refused():
    with pytest.raises(ValueError, match="friction") as err:
        gym.make("drivesim/RandomTrack-v0", friction=0.5, randomize="mild")
    assert "randomize" in str(err.value)
    gym.make("drivesim/RandomTrack-v0", friction=0.5, randomize={"sensor_noise": [0.0, 0.2]})  # no overlap: fine


def test_none_keeps_every_trajectory():
    for env_id in ("drivesim/Track-v0", "drivesim/RandomTrack-v0"):
        plain = rollout_digest(env_id, 3)
        assert rollout_digest(env_id, 3, randomize="none") == plain
        assert rollout_digest(env_id, 3, randomize={}) == plain
        assert rollout_digest(env_id, 3, randomize="mild") != plain


def test_none_reproduces_the_stored_scenario_hashes():
    from scenarios.registry import get_scenario
    from scenarios.runner import run_scenario

    runs = json.load(open("scenarios/baselines/builtin.reference.json"))["runs"]
    for name in ("lap-generated", "slalom", "variable-grip"):
        result = run_scenario(get_scenario(name), 0, "reference", env_overrides={"randomize": "none"})
        assert result.trajectory_hash == runs[f"{name}/seed=0"]["trajectory_hash"], name


def _draws(env_id, seed, resets=1, **kwargs):
    env = gym.make(env_id, **kwargs)
    out = [env.reset(seed=seed)[1]["randomization"]]
    for _ in range(resets - 1):
        out.append(env.reset()[1]["randomization"])
    return out


def test_same_seed_same_draws_and_trajectory_and_other_seeds_differ():
    a = _draws("drivesim/RandomTrack-v0", 7, resets=3, randomize="full")
    assert a == _draws("drivesim/RandomTrack-v0", 7, resets=3, randomize="full")
    assert a[0] != a[1] != a[2]
    assert a[0] != _draws("drivesim/RandomTrack-v0", 8, randomize="full")[0]
    d = rollout_digest("drivesim/RandomTrack-v0", 7, steps=300, randomize="full")
    assert d == rollout_digest("drivesim/RandomTrack-v0", 7, steps=300, randomize="full")


def test_same_draws_and_trajectory_in_another_process():
    code = textwrap.dedent("""
        import json, sys
        sys.path.insert(0, "tests")
        import gymnasium as gym, drivesim
        from test_sim_env import rollout_digest
        env = gym.make("drivesim/RandomTrack-v0", randomize="full")
        draws = env.reset(seed=11)[1]["randomization"]
        print(json.dumps([draws, rollout_digest("drivesim/RandomTrack-v0", 11, randomize="full")]))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    draws, digest = json.loads(out.stdout)
    assert draws == json.loads(json.dumps(_draws("drivesim/RandomTrack-v0", 11, randomize="full")[0]))
    assert digest == rollout_digest("drivesim/RandomTrack-v0", 11, randomize="full")


def test_info_reports_what_was_drawn_and_the_env_uses_it():
    table = {k: PRESETS["full"][k] for k in ("width_scale", "friction", "sensor_noise", "sensor_dropout")}
    env = gym.make("drivesim/RandomTrack-v0", randomize={**table, "obstacles": [3, 5], "action_delay": 2})
    lows = {k: v[0] for k, v in PRESETS["full"].items() if isinstance(v, tuple)}
    highs = {k: v[1] for k, v in PRESETS["full"].items() if isinstance(v, tuple)}
    for seed in range(4):
        _, info = env.reset(seed=seed)
        sim = env.unwrapped
        drawn = info["randomization"]
        assert drawn["preset"] == "custom"
        for key in ("friction", "sensor_noise", "sensor_dropout", "width_scale"):
            assert lows[key] <= drawn[key] <= highs[key], key
        assert info["friction"] == drawn["friction"] == sim.car.friction
        assert sim.track.width == pytest.approx(drawn["width"])
        assert drawn["action_delay"] == 2 and len(sim._delayed) == 2
        assert 3 <= len(drawn["obstacles"]) <= 5 and len(sim.obstacles) == len(drawn["obstacles"])
        for ob in drawn["obstacles"]:  # each box on the road with a free lane beside it
            half = sim.track.half_width
            far, near = abs(ob["offset"]) + ob["width"] / 2, abs(ob["offset"]) - ob["width"] / 2
            assert far <= half + 1e-6 and half + near >= PASSING_LANE - 1e-6
        # the world's conditions stay the same through the episode: the steps report the same draw
        _, _, _, _, step_info = env.step(np.zeros(2, np.float32))
        assert step_info["randomization"] == drawn


def test_sensor_noise_and_dropout_are_drawn_and_applied():
    noisy = gym.make("drivesim/Track-v0", randomize={"sensor_noise": 2.0, "sensor_dropout": 0.5})
    clean = gym.make("drivesim/Track-v0")
    obs_n, info = noisy.reset(seed=0)
    obs_c, _ = clean.reset(seed=0)
    assert info["randomization"]["sensor_noise"] == 2.0 and info["randomization"]["sensor_dropout"] == 0.5
    assert np.mean(obs_n[:16] == 1.0) > 0.2  # about half the rays drop out
    assert not np.allclose(obs_n[:16], obs_c[:16])


def test_heldout_tracks_draw_per_track_seed_the_same_for_every_driver():
    """Held-out evaluation on Track-v0 with random:SEED: the draws are a function of SEED and
    the episode seed, whoever drives and whatever happened before."""
    def heldout(track, seed=0):
        return _draws("drivesim/Track-v0", seed, track=track, randomize="full")[0]

    first = heldout("random:1000000")
    assert first == heldout("random:1000000")
    assert first != heldout("random:1000001")  # another track, other conditions
    assert first != heldout("random:1000000", seed=1)
    # a driver that crashed in an earlier episode does not change the next episode's draw
    env = gym.make("drivesim/Track-v0", track="random:1000000", randomize="full")
    env.reset(seed=5)
    for _ in range(50):
        if any(env.step(np.array([1.0, 1.0], np.float32))[2:4]):
            break
    assert env.reset(seed=0)[1]["randomization"] == first


def test_reference_driver_laps_randomised_heldout_tracks():
    """The presets stand for drivable roads: the reference driver laps them cleanly."""
    from drivesim.evaluation import heldout_tracks, lap_trials, summary

    results = lap_trials(lambda env: drivesim.ReferenceDriver(env), heldout_tracks(3), randomize="full")
    assert summary(results)["completion"] == 1.0


def test_scenario_files_take_randomize_and_name_a_bad_key(tmp_path):
    import scenarios
    from scenarios import ScenarioError, load_scenario

    good = tmp_path / "wet.toml"
    good.write_text('description = "x"\n[env]\ntrack = "oval"\nrandomize = { base = "mild", friction = [0.5, 0.7] }\n')
    env = scenarios.make(str(good))
    assert 0.5 <= env.reset(seed=0)[1]["randomization"]["friction"] <= 0.7
    bad = tmp_path / "bad.toml"
    bad.write_text('description = "x"\n[env]\ntrack = "oval"\nrandomize = { fricton = [0.5, 0.7] }\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(bad)
    assert err.value.field == "env.randomize" and "fricton" in str(err.value)


def test_randomised_traffic_is_placed_reported_and_driven():
    table = {"traffic": [3, 3], "traffic_speed": [12.0, 12.0], "traffic_behaviour": {"calm": 1.0}}
    env = gym.make("drivesim/RandomTrack-v0", randomize=table)
    _, info = env.reset(seed=2)
    cars = info["randomization"]["traffic"]
    fleet = env.unwrapped.fleet
    assert len(cars) == 3 and fleet.n == 3
    assert all(c["behaviour"] == "calm" and c["desired_speed"] == 12.0 for c in cars)
    np.testing.assert_allclose(sorted(fleet.s), sorted(c["s"] for c in cars), atol=0.5)
    assert _draws("drivesim/RandomTrack-v0", 3, randomize=table)[0]["traffic"] != cars
    with pytest.raises(ValueError, match="traffic"):
        gym.make("drivesim/Track-v0", traffic=2, randomize=table)


def test_a_stopped_car_stands_on_the_shoulder():
    env = gym.make("drivesim/Track-v0", track="oval", randomize={"traffic": 2, "traffic_behaviour": "stopped"})
    _, info = env.reset(seed=0)
    half = env.unwrapped.track.half_width
    assert [abs(c["offset"]) for c in info["randomization"]["traffic"]] == [pytest.approx(half - 1.25)] * 2
    assert all("desired_speed" not in c for c in info["randomization"]["traffic"])


def test_stopped_in_lane_puts_some_stopped_cars_in_the_road_beside_a_free_lane():
    table = {"traffic": 3, "traffic_behaviour": "stopped", "stopped_in_lane": 0.5}
    env = gym.make("drivesim/Track-v0", track="oval", randomize=table)
    half = env.unwrapped.track.half_width
    in_road = on_shoulder = 0
    for seed in range(20):
        _, info = env.reset(seed=seed)
        for car in info["randomization"]["traffic"]:
            off = abs(car["offset"])
            if off == pytest.approx(half - 1.25):
                on_shoulder += 1
            else:  # in the road: a 5 m lane free on its other side, inside the traffic model's limit
                assert half - (off - 0.9) >= PASSING_LANE - 1e-6 or half + (off - 0.9) >= PASSING_LANE
                assert off <= half - 0.9 - 0.3 + 1e-6
                in_road += 1
    assert 0.3 < in_road / (in_road + on_shoulder) < 0.7
    assert env.unwrapped.fleet.n == 3 and np.all(env.unwrapped.fleet.speed == 0.0)
    # off by default: the full preset's draws (and so its held-out sets) are unchanged by the key's existence
    assert Randomization.parse("full").stopped_in_lane is None
    assert not Randomization.parse({"stopped_in_lane": 1.0}).active  # it only shapes traffic's draws
    with pytest.raises(ValueError, match=r"randomize.stopped_in_lane.*must lie in \[0, 1\]"):
        gym.make("drivesim/Track-v0", randomize={"traffic": 1, "stopped_in_lane": 1.5})


def test_obstacle_centred_puts_boxes_astride_the_centreline_beside_a_free_lane():
    def boxes(table):
        env = gym.make("drivesim/RandomTrack-v0", randomize=table)
        out = []
        for seed in range(60):
            _, info = env.reset(seed=seed)
            half = env.unwrapped.track.half_width
            out += [(box, half) for box in info["randomization"].get("obstacles", [])]
        return out

    def astride(found):
        return sum(abs(box["offset"]) <= box["width"] / 2 for box, _ in found) / len(found)

    plain = boxes({"base": "full"})
    centred = boxes({"base": "full", "obstacle_centred": 1.0})
    assert astride(plain) < 0.1 and astride(centred) > 0.3
    for box, half in centred:  # astride or not, a 5 m lane is free on one side
        side = half - abs(box["offset"]) - box["width"] / 2
        assert max(side, 2 * half - box["width"] - side) >= PASSING_LANE - 1e-6
    # off by default, so the full preset's held-out draws are unchanged
    assert Randomization.parse("full").obstacle_centred is None
    assert not Randomization.parse({"obstacle_centred": 1.0}).active  # it only shapes the boxes' draws
    with pytest.raises(ValueError, match=r"randomize.obstacle_centred.*must lie in \[0, 1\]"):
        gym.make("drivesim/Track-v0", randomize={"obstacles": 1, "obstacle_centred": -0.5})


def _reference_laps_cleanly(env, obs) -> bool:
    """The reference driver drives the episode just reset to its first lap: one lap, no collision?"""
    driver, done = drivesim.ReferenceDriver(env), False
    while not done:
        obs, _, terminated, truncated, info = env.step(driver(obs))
        done = terminated or truncated or info["laps"] >= 1
    return info["laps"] == 1 and info["collisions"] == 0


def test_obstacle_cluster_puts_an_episodes_boxes_in_one_stretch_that_the_reference_driver_laps():
    """Spread round the lap, boxes are 100 m and more apart and the object list never holds more than
    one; a slalom or road works put several in it at once (bench/RESULTS.md, thirteenth session)."""
    from drivesim.randomize import MIN_SPACING

    def gaps(table, seeds=range(12)):
        env = gym.make("drivesim/RandomTrack-v0", randomize=table)
        out, laps = [], 0
        for seed in seeds:
            obs, info = env.reset(seed=seed)
            length = env.unwrapped.track.length
            s = np.sort([box["s"] for box in info["randomization"]["obstacles"]])
            steps = np.diff(np.concatenate([s, [s[0] + length]]))  # round the lap, the last back to the first
            out.append(np.sort(steps)[:-1])  # all but the stretch without boxes
            if seed < 3:
                laps += _reference_laps_cleanly(env, obs)
        return out, laps

    clustered, laps = gaps({"obstacles": 5, "obstacle_cluster": 1.0})
    assert laps == 3
    for steps in clustered:
        assert len(steps) == 4 and np.all(steps >= MIN_SPACING - 1e-6) and np.all(steps <= 1.5 * MIN_SPACING + 1e-6)
    spread, _ = gaps({"obstacles": 5}, seeds=range(3, 12))
    assert np.median(np.concatenate(spread)) > 2 * MIN_SPACING
    # off by default: the presets' draws are unchanged, and it only shapes the boxes' draws
    assert Randomization.parse("full").obstacle_cluster is None
    assert not Randomization.parse({"obstacle_cluster": 1.0}).active
    with pytest.raises(ValueError, match=r"randomize.obstacle_cluster.*must lie in \[0, 1\]"):
        gym.make("drivesim/Track-v0", randomize={"obstacles": 1, "obstacle_cluster": 2})


def test_obstacle_slalom_puts_four_to_eight_boxes_on_alternate_sides_that_the_reference_driver_laps():
    """Boxes on random sides rarely make the car weave; the builtin ``slalom`` does, and every
    distilled driver slowed there where the reference driver holds full throttle (bench/RESULTS.md,
    seventeenth session)."""
    from drivesim.randomize import MIN_SPACING, SLALOM_BOXES

    env = gym.make("drivesim/RandomTrack-v0", randomize={"obstacles": [0, 2], "obstacle_slalom": 1.0})
    laps = 0
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        boxes = info["randomization"]["obstacles"]  # in the order they stand after the start
        assert SLALOM_BOXES[0] <= len(boxes) <= SLALOM_BOXES[1], boxes  # its own count, not the table's 0-2
        sides = np.sign([box["offset"] for box in boxes])
        assert np.all(sides != 0) and np.all(sides[1:] == -sides[:-1]), boxes
        length = env.unwrapped.track.length
        steps = np.diff([box["s"] for box in boxes]) % length
        assert np.all(steps >= MIN_SPACING - 1e-6) and np.all(steps <= 1.5 * MIN_SPACING + 1e-6), steps
        if seed < 3:
            laps += _reference_laps_cleanly(env, obs)
    assert laps == 3
    # off by default (the presets' draws are unchanged), and without it a table's boxes are as they were
    assert Randomization.parse("full").obstacle_slalom is None
    assert not Randomization.parse({"obstacle_slalom": 1.0}).active
    never = gym.make("drivesim/RandomTrack-v0", randomize={"obstacles": [0, 2], "obstacle_slalom": 0.0})
    assert max(len(never.reset(seed=seed)[1]["randomization"]["obstacles"]) for seed in range(8)) <= 2
    with pytest.raises(ValueError, match=r"randomize.obstacle_slalom.*must lie in \[0, 1\]"):
        gym.make("drivesim/Track-v0", randomize={"obstacles": 1, "obstacle_slalom": 1.5})


def test_a_stopped_car_in_the_road_is_passed_by_the_reference_driver():
    env = gym.make("drivesim/Track-v0", track="oval", max_steps=1500,
                   randomize={"traffic": 2, "traffic_behaviour": "stopped", "stopped_in_lane": 1.0})
    _, info = env.reset(seed=1)
    half = env.unwrapped.track.half_width
    assert all(abs(c["offset"]) < half - 1.25 - 0.5 for c in info["randomization"]["traffic"])
    driver = drivesim.ReferenceDriver(env)
    obs, done = None, False
    while not done:
        obs, _, terminated, truncated, info = env.step(driver(obs))
        done = terminated or truncated or info["laps"] >= 1
    assert info["laps"] == 1 and info["collisions"] == 0


def test_an_episode_has_obstacles_or_traffic_not_both():
    env = gym.make("drivesim/RandomTrack-v0", randomize={"base": "full", "obstacles": [2, 3], "traffic": [2, 3]})
    kinds = set()
    for seed in range(8):
        drawn = env.reset(seed=seed)[1]["randomization"]
        assert not (drawn["obstacles"] and drawn["traffic"])
        kinds.add("obstacles" if drawn["obstacles"] else "traffic")
        assert (env.unwrapped.fleet is None) == (not drawn["traffic"])
    assert kinds == {"obstacles", "traffic"}


def test_track_scale_enlarges_the_track_keeps_width_and_obstacles_and_leaves_presets_alone():
    full = Randomization.parse("full")
    assert full.track_scale is None and Randomization.parse("mild").track_scale is None
    plain = gym.make("drivesim/Track-v0", track="oval", obstacles=[{"s": 60.0, "offset": 3.0, "length": 1.0, "width": 1.0}])
    plain.reset(seed=0)
    base = plain.unwrapped.track
    env = gym.make("drivesim/Track-v0", track="oval", obstacles=[{"s": 60.0, "offset": 3.0, "length": 1.0, "width": 1.0}],
                   randomize={"track_scale": [1.5, 2.5]})
    for seed in range(3):
        _, info = env.reset(seed=seed)
        track = env.unwrapped.track
        scale = track.length / base.length
        assert 1.5 - 1e-6 <= scale <= 2.5 + 1e-6 and info["randomization"]["length"] == pytest.approx(track.length)
        assert track.width == base.width
        (ob,) = track.obstacles  # the box stays beside the centreline, at its place along the track
        _, s, lat = track.project(ob.x, ob.y)
        assert lat == pytest.approx(3.0, abs=0.05) and s == pytest.approx(60.0 * scale, rel=0.01)
    with pytest.raises(ValueError, match="randomize.track_scale"):
        gym.make("drivesim/RandomTrack-v0", randomize={"track_scale": [0.4, 1.0]})
    # with full's keys and a scale, a generated track is enlarged and still drawn reproducibly
    table = {"base": "full", "track_scale": [1.0, 2.0]}
    a = gym.make("drivesim/RandomTrack-v0", randomize=table)
    b = gym.make("drivesim/RandomTrack-v0", randomize=table)
    assert a.reset(seed=5)[1]["randomization"] == b.reset(seed=5)[1]["randomization"]
    big = gym.make("drivesim/RandomTrack-v0", randomize={"track_scale": 2.0})
    for seed in range(3):  # the car starts on the enlarged track, at its start, and drives off cleanly
        big.reset(seed=seed)
        sim = big.unwrapped
        x, y = sim.car.body.position
        sx, sy, _ = sim.track.start_pose
        assert abs(sim.track.project(x, y)[2]) < 1.0 and np.hypot(x - sx, y - sy) < 1.0
        assert not any(big.step(np.array([0.0, 0.5], np.float32))[2] for _ in range(20))


def _sharpest_radius(track) -> float:
    return 1.0 / float(smoothed_curvature(track.centerline, absolute=True).max())


def test_track_scale_below_one_tightens_the_bends_to_a_drivable_limit_and_the_reference_laps_them():
    from drivesim.resize import SHRINK_MARGIN, shrunk

    for seed in range(8):
        track = generate_track(seed)
        small = shrunk(track, 0.5)  # deeper than any generated track allows: raised to its limit
        assert small.width == track.width and small.length < 0.75 * track.length
        assert _sharpest_radius(small) < _sharpest_radius(track)
        assert _sharpest_radius(small) >= track.half_width + SHRINK_MARGIN - 0.05
    env = gym.make("drivesim/RandomTrack-v0", randomize={"base": "full", "track_scale": [0.6, 0.6]})
    driver = drivesim.ReferenceDriver(env)
    for seed in range(3):  # still valid tracks: the reference driver laps them without a touch
        obs, info = env.reset(seed=seed)
        driver.reset()
        assert _sharpest_radius(env.unwrapped.track) < 12.0  # tighter than a generated track may be
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(driver(obs))
            done = terminated or truncated
        assert info["laps"] >= 1 and info["collisions"] == 0, (seed, info["laps"], info["collisions"])


def test_a_track_with_its_own_obstacles_is_not_shrunk():
    env = gym.make("drivesim/Track-v0", track="oval", obstacles=[{"s": 60.0, "offset": 3.0, "length": 1.0, "width": 1.0}],
                   randomize={"track_scale": 0.6})
    plain = gym.make("drivesim/Track-v0", track="oval", obstacles=[{"s": 60.0, "offset": 3.0, "length": 1.0, "width": 1.0}])
    _, info = env.reset(seed=0)
    plain.reset(seed=0)
    assert info["randomization"]["length"] == pytest.approx(plain.unwrapped.track.length)


def test_width_scale_above_one_widens_the_road_as_far_as_it_has_room_and_the_reference_passes_a_slow_car():
    """Generated roads are 6-14 m wide with the full preset, where the reference driver mostly follows a slow
    car; on a wider road it passes at speed (bench/RESULTS.md, fourteenth session)."""
    from drivesim.resize import SHRINK_MARGIN, widened
    from drivesim.tracks import check_edges, load_track

    oval = load_track("oval")
    assert widened(oval, 1.5).width == pytest.approx(21.0) and widened(oval, 1.0) is oval
    for name in [f"switchback:{seed}" for seed in range(1, 9)] + ["hairpins"]:
        track = load_track(name)
        wide = widened(track, 2.0)
        assert track.width <= wide.width <= 2 * track.width
        check_edges(name, wide)  # its walls never cross, where two legs run side by side
        assert _sharpest_radius(wide) >= wide.half_width + SHRINK_MARGIN - 1e-6
    assert min(widened(load_track(f"switchback:{s}"), 2.0).width / load_track(f"switchback:{s}").width
               for s in range(1, 9)) < 1.5  # some legs run too close for twice the width
    # drawn per episode: the report names the width driven, and the reference driver passes a slow car on it
    env = gym.make("drivesim/Track-v0", track="oval", max_steps=1500, traffic=[{"s": 200.0, "speed": 8.0,
                   "desired_speed": 8.0, "overtake": False}], randomize={"width_scale": [1.3, 1.5]})
    obs, info = env.reset(seed=0)
    assert 1.3 - 1e-6 <= info["randomization"]["width_scale"] <= 1.5 + 1e-6
    assert env.unwrapped.track.width == pytest.approx(info["randomization"]["width"])
    driver, done = drivesim.ReferenceDriver(env), False
    while not done:
        obs, _, terminated, truncated, info = env.step(driver(obs))
        done = terminated or truncated or info["laps"] >= 1
    assert info["laps"] == 1 and info["collisions"] == 0 and info["lap_times"][0] < 42.0


def test_width_scale_keeps_a_track_files_own_traffic(tmp_path):
    """Narrowing rebuilt the track without its file's cars: the episode then had no traffic at all."""
    oval = drivesim.tracks.load_track("oval")
    points = ", ".join(f"[{x:.2f}, {y:.2f}]" for x, y in oval.centerline[::4])
    path = tmp_path / "busy-oval.toml"
    path.write_text(f'name = "busy-oval"\nwidth = {oval.width}\ncenterline = [{points}]\n\n'
                    '[[traffic]]\ns = 100.0\nspeed = 8.0\n')
    for share, width in ((0.7, 0.7 * oval.width), (1.2, 1.2 * oval.width), (None, oval.width)):
        env = gym.make("drivesim/Track-v0", track=str(path),
                       **({"randomize": {"width_scale": [share, share]}} if share else {}))
        env.reset(seed=0)
        track, fleet = env.unwrapped.track, env.unwrapped.fleet
        assert track.width == pytest.approx(width)
        assert fleet is not None and [car.s for car in fleet.cars] == [100.0], share


def test_a_stopped_car_drawn_at_the_edge_of_its_room_is_never_rounded_outside_the_track():
    """In the road, a stopped car stands up to the traffic model's limit from the centreline; the
    drawn table is written to the millimetre, and a draw within 0.5 mm of the limit once rounded
    past it, which refused the table mid-run (a training run's crash on a 7.10 m road)."""
    from drivesim.tracks import load_track
    from drivesim.traffic import max_offset, parse_traffic

    # 7.1014 m: room for the car in the road is 2.3493-2.3507 m, so a sixth of the draws round up
    track = load_track("oval").with_width(7.1014)
    rand = Randomization.parse({"traffic": 3, "traffic_behaviour": "stopped", "stopped_in_lane": 1.0})
    offsets = []
    for seed in range(60):
        cars = rand._draw_traffic(np.random.default_rng(seed), track, [])
        parse_traffic(cars, track, "randomize.traffic")  # refuses an offset outside the track
        offsets += [abs(c["offset"]) for c in cars]
    assert max(offsets) <= max_offset(track) and max(offsets) == pytest.approx(max_offset(track), abs=1e-3)
    assert all(o == round(o, 3) for o in offsets)  # still whole millimetres
