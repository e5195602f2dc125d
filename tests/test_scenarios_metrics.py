"""Graded metrics (scenarios/metrics.py) and the per-step recorder (scenarios/trajectory.py)."""

import math

import numpy as np
import pytest

import scenarios
from scenarios.baseline import load_baseline
from scenarios.metrics import TTC_HORIZON, _comfort, _wall_margin_time, reference_distance, time_to_collision
from scenarios.runner import check_criteria, run_scenario


def box(x, y, heading=0.0, vx=0.0, vy=0.0, length=4.5, width=1.8):
    return [x, y, heading, vx, vy, length, width]


def ttc(ego, *actors):
    return time_to_collision(np.array([ego]), np.array([list(actors)]))[0]


def test_time_to_collision_head_on_with_a_static_box_is_exact():
    # ego's front at 2.25 m, the box's back at 19.5 m: 17.25 m at 10 m/s
    assert ttc(box(0, 0, vx=10), box(20, 0, length=1, width=1)) == pytest.approx([1.725])


def test_time_to_collision_misses_touches_and_moving_actors():
    far_side = box(20, 3.0, length=1, width=1)  # 3 m aside: the 1.8 m car passes it
    assert ttc(box(0, 0, vx=10), far_side) == pytest.approx([TTC_HORIZON])
    assert ttc(box(0, 0, vx=10), box(2, 0.5)) == pytest.approx([0.0])  # overlapping now
    assert ttc(box(0, 0, vx=10), box(10, 0, vx=10)) == pytest.approx([TTC_HORIZON])  # same speed, never closes
    # a car 30 m ahead coming at 5 m/s: closing at 15 m/s over 30 - 4.5 m
    assert ttc(box(0, 0, vx=10), box(30, 0, heading=math.pi, vx=-5)) == pytest.approx([25.5 / 15])
    # a crossing car: the boxes meet when the ego's front reaches its near side
    t = ttc(box(0, 0, vx=10), box(20, -20, heading=math.pi / 2, vy=10, length=4.5, width=1.8))[0]
    assert 1.6 < t < 2.0
    # rotating the whole scene changes nothing
    c, s = math.cos(0.7), math.sin(0.7)
    rot = lambda x, y: (c * x - s * y, s * x + c * y)  # noqa: E731
    ego = box(0, 0, 0.7, *rot(10, 0))
    other = box(*rot(20, 0), 0.7, 0, 0, 1, 1)
    assert ttc(ego, other) == pytest.approx([1.725])


def test_comfort_on_a_circle_matches_uniform_circular_motion():
    v, r, dt = 10.0, 50.0, 0.05
    t = np.arange(400) * dt
    ang = v / r * t
    a = {"x": r * np.cos(ang), "y": r * np.sin(ang), "heading": ang + math.pi / 2, "time": t,
         "collisions": np.zeros_like(t)}
    lateral, jerk = _comfort(a)
    assert lateral == pytest.approx(v * v / r, rel=0.01)
    assert jerk == pytest.approx(v ** 3 / r ** 2, rel=0.02)
    # steps from the first collision on are left out (an impact is not discomfort)
    a["x"] = a["x"].copy()
    a["x"][300:] += 5.0
    a["collisions"] = (t >= 300 * dt).astype(float)
    assert _comfort(a)[0] == pytest.approx(v * v / r, rel=0.01)


def test_wall_margin_time_counts_the_steps_closer_than_the_margin():
    t = np.arange(11) * 0.05
    clearance = np.array([2, 2, 0.4, 0.3, 0.2, 1, 1, 0.1, 2, 2, 2], dtype=float)
    assert _wall_margin_time({"time": t, "clearance": clearance}) == pytest.approx(4 * 0.05)
    assert _wall_margin_time({"time": t, "clearance": np.full(11, np.nan)}) is None


def test_reference_distance_on_a_huge_circle_is_accelerate_then_cruise():
    theta = np.linspace(0, 2 * np.pi, 6000, endpoint=False)  # a vertex every metre, as on drivesim's tracks
    circle = np.stack([1e3 * np.cos(theta), 1e3 * np.sin(theta)], axis=1)  # the bend never limits 20 m/s
    a = 0.55 * 9.81
    v = 20.0
    t_acc = v / a
    assert reference_distance(circle, 0, t_acc / 2, 1.0, v) == pytest.approx(0.5 * a * (t_acc / 2) ** 2, rel=0.02)
    assert reference_distance(circle, 0, 60.0, 1.0, v) == pytest.approx(v * v / (2 * a) + v * (60 - t_acc), rel=0.01)


def test_runs_report_the_graded_metrics_without_changing_the_trajectory():
    base = load_baseline(scenarios.load_suite("builtin").baseline)
    oval = run_scenario(scenarios.get_scenario("lap-oval"), 0, "reference")
    assert oval.trajectory_hash == base["runs"]["lap-oval/seed=0"]["trajectory_hash"]
    m = oval.metrics
    assert 0.8 < m["progress_ratio"] < 1.1  # the reference driver nearly keeps up with the reference line
    assert m["min_ttc"] == TTC_HORIZON  # nothing to hit on the oval
    assert 3.0 < m["peak_lateral_accel"] < 10.0  # 50 m bends at the grip limit
    assert m["peak_jerk"] > 0 and m["wall_margin_time"] == 0.0
    slalom = run_scenario(scenarios.get_scenario("slalom"), 0, "reference")
    assert slalom.trajectory_hash == base["runs"]["slalom/seed=0"]["trajectory_hash"]
    assert slalom.metrics["min_ttc"] < 2.0  # the boxes feed the time to collision
    crawl = run_scenario(scenarios.get_scenario("lap-oval"), 0, "random")
    assert crawl.metrics["progress_ratio"] < 0.1


def test_moving_actors_feed_the_time_to_collision(monkeypatch):
    """An env with traffic gives ``actor_states()``; here a car parked across the oval's
    first straight, 60 m ahead, as the traffic would report it."""
    from drivesim.env import DriveEnv

    def actor_states(self):
        x, y, h = self.track.start_pose
        return np.array([[x + 60 * math.cos(h), y + 60 * math.sin(h), h + math.pi / 2, 0.0, 0.0, 4.5, 1.8]])

    monkeypatch.setattr(DriveEnv, "actor_states", actor_states, raising=False)
    run = run_scenario(scenarios.get_scenario("lap-oval"), 0, "reference")
    assert run.metrics["min_ttc"] < 1.0  # the reference driver does not know about it: it drives at it


def test_criteria_on_graded_metrics(tmp_path):
    p = tmp_path / "strict.toml"
    p.write_text('description = "slalom with a time-to-collision floor"\n[env]\ntrack = "oval"\n'
                 'obstacles = [{s = 60.0, offset = 0.0, length = 1.0, width = 1.0}]\n'
                 '[criteria]\nmin_ttc = 3.0\nmax_lateral_accel = 100.0\nmin_progress_ratio = 0.0\n')
    sc = scenarios.load_scenario(p)
    run = run_scenario(sc, 0, "zero")
    assert run.status == "pass"  # a car that never moves never closes on the box
    failures = check_criteria(sc, {**run.metrics, "min_ttc": 0.4})
    assert failures == ["min_ttc = 3.0: min_ttc was 0.4"]
    bad = tmp_path / "bad.toml"
    bad.write_text('description = "x"\n[env]\ntrack = "oval"\n[criteria]\nmin_ttc = -1\n')
    with pytest.raises(scenarios.ScenarioError, match="criteria.min_ttc"):
        scenarios.load_scenario(bad)
