"""Track files, validation errors, the generator."""

import math
import textwrap

import numpy as np
import pytest

from drivesim.tracks import Track, TrackError, generate_track, list_tracks, load_track

SQUARE = "[[0, 0], [100, 0], [100, 100], [0, 100]]"


def write(tmp_path, text, name="t.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def circle(r=60.0, n=24):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [[float(r * math.cos(t)), float(r * math.sin(t))] for t in a]


def test_at_least_three_builtin_tracks_load():
    names = list_tracks()
    assert {"oval", "hairpins", "flow"} <= set(names)
    for name in names:
        t = load_track(name)
        assert t.name == name and t.width > 0 and t.length > 300
        assert t.centerline.shape[1] == 2 and len(t.centerline) > 50
        # the walls never come closer than the width: the resampled line is smooth enough
        assert 1 / np.abs(t.curvature).max() >= t.width / 2


def test_the_technical_track_has_hairpins_and_the_fast_one_flows():
    tech, fast = load_track("hairpins"), load_track("flow")
    assert 1 / np.abs(tech.curvature).max() < 15.0  # hairpins
    assert 1 / np.abs(fast.curvature).max() > 60.0  # flowing
    assert len(tech.obstacles) >= 1


def test_loading_by_path_and_optional_fields(tmp_path):
    p = write(tmp_path, f"""
        name = "ring"
        width = 10.0
        centerline = {circle()}
        [start]
        x = 60.0
        y = 0.0
        heading = 90
        [[obstacles]]
        x = 0.0
        y = 60.0
        length = 2.0
        width = 1.0
        [[obstacles]]
        s = 50.0
        offset = 2.0
        length = 1.0
        width = 1.0
        angle = 45
    """)
    t = load_track(p)
    assert t.name == "ring" and t.width == 10.0
    assert t.start == pytest.approx((60.0, 0.0, math.pi / 2))
    assert len(t.obstacles) == 2
    ob = t.obstacles[1]
    x, y, h = t.point_at(50.0, 2.0)
    assert (ob.x, ob.y) == pytest.approx((x, y))
    assert ob.angle == pytest.approx(h + math.pi / 4)
    assert load_track(str(p)).length == pytest.approx(2 * math.pi * 60, rel=0.01)


@pytest.mark.parametrize(
    "body, field, problem",
    [
        ('width = 10.0\ncenterline = ' + SQUARE, "name", "missing"),
        ('name = "x"\ncenterline = ' + SQUARE, "width", "missing"),
        ('name = "x"\nwidth = 10.0', "centerline", "missing"),
        ('name = "x"\nwidth = "wide"\ncenterline = ' + SQUARE, "width", "must be a number"),
        ('name = "x"\nwidth = -3.0\ncenterline = ' + SQUARE, "width", "must be positive"),
        ('name = 5\nwidth = 10.0\ncenterline = ' + SQUARE, "name", "string"),
        ('name = "x"\nwidth = 10.0\ncenterline = [[0, 0], [100, 0], [50, 80]]', "centerline", "too few points"),
        ('name = "x"\nwidth = 10.0\ncenterline = [[0, 0], [100, 0], [100, "a"], [0, 100]]', "centerline", "point 2"),
        ('name = "x"\nwidth = 10.0\ncenterline = [[0, 0], [100, 100], [100, 0], [0, 100]]', "centerline", "self-intersecting (segments 0 and 2 cross)"),
        ('name = "x"\nwidth = 30.0\ncenterline = ' + str(circle(r=12.0)), "centerline", "too tightly curved"),
        ('name = "x"\nwidth = 10.0\nwidht = 3\ncenterline = ' + SQUARE, "widht", "unknown field"),
        ('name = "x"\nwidth = 10.0\nsmooth = "yes"\ncenterline = ' + SQUARE, "smooth", "true or false"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[[obstacles]]\nx = 1.0\ny = 2.0\nlength = 1.0', "obstacles[0]", "missing 'width'"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[[obstacles]]\nx = 1.0\ny = 2.0\nlength = 0\nwidth = 1', "obstacles[0].length", "positive"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[start]\nx = 1.0', "start", "missing 'y'"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[start]\nx = 1.0\ny = 1.0\nheading = "north"', "start.heading", "number"),
        ('name = "x"\nwidth = [10.0]\ncenterline = ' + SQUARE, "width", "must be a number"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[start]\nx = 50.0\ny = 50.0', "start", "does not fit"),
        ('name = "x"\nwidth = 10.0\ncenterline = ' + SQUARE + '\n[[obstacles]]\nx = 1.0\ny = 0.5\nlength = 1\nwidth = 1',
         "obstacles[0]", "overlaps the start pose"),
    ],
)
def test_bad_files_name_the_file_the_field_and_the_problem(tmp_path, body, field, problem):
    p = write(tmp_path, body, name="bad_track.toml")
    with pytest.raises(TrackError) as e:
        load_track(p)
    msg = str(e.value)
    assert msg.startswith(f"bad_track.toml: {field}: "), msg
    assert problem in msg, msg
    assert isinstance(e.value, ValueError)


def test_two_parts_of_the_track_too_close_are_rejected(tmp_path):
    # a peanut with a gentle waist only 12 m across, for a 14 m-wide track: the walls cross
    th = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    pts = np.stack([150 * np.cos(th), 60 * np.sin(th) * (0.1 + 0.9 * np.cos(th) ** 2)], 1).round(2).tolist()
    p = write(tmp_path, f'name = "peanut"\nwidth = 14.0\ncenterline = {pts}', name="peanut.toml")
    with pytest.raises(TrackError, match=r"peanut.toml: centerline: the track's edges cross near points \d+ and \d+"):
        load_track(p)
    # the same shape, narrower, is fine
    load_track(write(tmp_path, f'name = "peanut"\nwidth = 8.0\ncenterline = {pts}', name="ok.toml"))


def test_not_toml_and_missing_file_and_unknown_name(tmp_path):
    p = write(tmp_path, "name = \n", name="broken.toml")
    with pytest.raises(TrackError, match="broken.toml: .*not valid TOML"):
        load_track(p)
    with pytest.raises(TrackError, match="no such file"):
        load_track(tmp_path / "nope.toml")
    with pytest.raises(TrackError, match="unknown built-in track"):
        load_track("nürburgring")
    with pytest.raises(TrackError, match="random:abc"):
        load_track("random:abc")


def test_from_points_validates_too():
    with pytest.raises(TrackError, match="mine: centerline: too few points"):
        Track.from_points("mine", 10.0, [[0, 0], [1, 0], [0, 1]])
    t = Track.from_points("mine", 10.0, circle(), start=(60.0, 0.0, 90.0))
    assert t.start_pose[2] == pytest.approx(math.pi / 2)


def test_generator_is_deterministic_and_varied():
    a, b = generate_track(123), generate_track(123)
    assert np.array_equal(a.centerline, b.centerline) and a.width == b.width
    c = generate_track(124)
    assert not np.array_equal(a.centerline, c.centerline)
    assert load_track("random:123").length == pytest.approx(a.length)
    lengths = {round(generate_track(s).length) for s in range(10)}
    assert len(lengths) == 10


def test_generator_always_gives_valid_tracks():
    for seed in list(range(150)) + [1_000_000 + s for s in range(30)] + [2**31 - 1, 987654321]:
        t = generate_track(seed)
        # re-validate from its own control points: must not raise
        Track.from_points("check", t.width, t.control_points, min_radius=10.0)
        assert 1 / np.abs(t.curvature).max() >= max(10.0, t.width / 2)
        assert 300 < t.length < 2500


def test_wall_simplification_stays_within_tolerance():
    from drivesim.polyline import simplify_closed

    for name in list_tracks():
        left, _ = load_track(name).edges()
        simple = simplify_closed(left, 0.02)
        assert 10 < len(simple) < len(left)
        a = simple
        b = np.roll(simple, -1, axis=0)
        d = b - a
        # distance of every original vertex to the nearest simplified segment
        p = left[:, None, :] - a[None, :, :]
        t = np.clip((p * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
        dist = np.linalg.norm(p - t[..., None] * d[None], axis=-1).min(axis=1)
        assert dist.max() <= 0.0201
