"""Scenario and suite files: the built-in ones load, bad ones give errors naming file, field and problem."""

import textwrap

import pytest

import scenarios
from drivesim_cli import main
from scenarios import ScenarioError, load_scenario
from scenarios.registry import builtin_suite_names


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


GOOD = """
    description = "a racetrack test"
    seeds = [0, 1]
    [env]
    id = "scenario/racetrack-v0"
    [criteria]
    max_collisions = 0
    min_progress = 10.0
"""


def test_every_builtin_scenario_and_suite_loads():
    items = scenarios.list_scenarios()
    names = [s.name for s in items]
    assert len(names) == len(set(names))
    for family in ("drivesim", "highway-env"):
        assert any(s.family == family for s in items) or family == "drivesim"
    for s in items:
        assert s.description and "\n" not in s.description
        assert s.seeds
        assert s.criteria, f"{s.name} has no success criteria"
    assert {"highway", "merge", "roundabout", "intersection", "racetrack"} <= set(names)
    for name in builtin_suite_names():
        suite = scenarios.load_suite(name)
        assert suite.scenarios


def test_good_file_loads(tmp_path):
    sc = load_scenario(write(tmp_path, "my-race.toml", GOOD))
    assert sc.name == "my-race"
    assert sc.seeds == (0, 1)
    assert sc.criteria == {"max_collisions": 0, "min_progress": 10.0}
    assert sc.family == "highway-env"
    assert sc.gym_id() == "scenarios:scenario/racetrack-v0"


@pytest.mark.parametrize(
    "text, field, problem",
    [
        ('description = "x"\n[env\n', None, "invalid TOML"),
        ('description = "x"\nseed = [0]\n[env]\nid = "scenario/racetrack-v0"\n', "seed", "did you mean 'seeds'"),
        ('seeds = [0]\n[env]\nid = "scenario/racetrack-v0"\n', "description", "missing"),
        ('description = "x"\nseeds = [-1]\n[env]\nid = "scenario/racetrack-v0"\n', "seeds[0]", "non-negative integer"),
        ('description = "x"\nseeds = []\n[env]\nid = "scenario/racetrack-v0"\n', "seeds", "non-empty"),
        ('description = "x"\n[env]\nid = "scenario/racetrack-v0"\n[criteria]\nmin_laps = "one"\n',
         "criteria.min_laps", "non-negative integer"),
        ('description = "x"\n[env]\nid = "scenario/racetrack-v0"\n[criteria]\nmax_colisions = 0\n',
         "criteria.max_colisions", "did you mean 'max_collisions'"),
        ('description = "x"\n[env]\nid = "scenario/racetrack-v0"\n[tolerances]\nlap_time = {abs = -1}\n',
         "tolerances.lap_time.abs", "non-negative"),
        ('description = "x"\n', "env", "missing"),
        ('description = "x"\n[env]\nid = "scenario/nowhere-v0"\n', "env.id", "unknown highway-env scenario"),
        ('description = "x"\n[env]\ntrack = "oval"\nfriction = -0.5\n', "env.friction", "number > 0"),
        ('description = "x"\n[env]\ntrack = "oval"\nfriction = [0.8, 0.4]\n', "env.friction", "low <= high"),
        ('description = "x"\n[env]\ntrack = "oval"\nsensor_dropout = 1.5\n', "env.sensor_dropout", "must be <= 1"),
        ('description = "x"\n[env]\ntrack = "oval"\nfrixion = 0.5\n', "env.frixion", "did you mean 'friction'"),
        ('description = "x"\n[env]\ntrack = "no/such/track.toml"\n', "env.track", "not found"),
        ('description = "x"\n[env]\ntrack = "random:abc"\n', "env.track", "random:SEED"),
        ('description = "x"\n[env]\nfriction = 0.5\n', "env.track", "missing"),
        ('name = "Bad Name"\ndescription = "x"\n[env]\ntrack = "oval"\n', "name", "lower-case"),
    ],
)
def test_malformed_scenario_names_file_field_and_problem(tmp_path, text, field, problem):
    p = write(tmp_path, "broken.toml", text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    err = info.value
    assert isinstance(err, ValueError)
    msg = str(err)
    assert str(p) in msg
    if field is None:
        assert err.field is None
    else:
        assert err.field == field and f"field '{field}'" in msg
    assert problem in msg


def test_unknown_scenario_name_is_a_clear_error():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'racetrak'.*did you mean racetrack"):
        scenarios.make("racetrak")
    with pytest.raises(ScenarioError, match="unknown scenario"):
        scenarios.resolve_env("no-such-scenario")
    with pytest.raises(ScenarioError, match="unknown suite 'nope'"):
        scenarios.load_suite("nope")


def test_suite_errors_name_the_suite_file_and_entry(tmp_path):
    write(tmp_path, "ok.toml", GOOD)
    suite = write(tmp_path, "suite.toml", 'scenarios = ["ok.toml", "racetrak"]\n')
    with pytest.raises(ScenarioError) as info:
        scenarios.load_suite(suite)
    assert str(suite) in str(info.value) and "scenarios[1]" in str(info.value)
    assert "unknown scenario 'racetrak'" in str(info.value)
    # an error inside a listed scenario file names that file
    write(tmp_path, "bad.toml", 'description = "x"\n[env]\nid = "scenario/racetrack-v0"\n[criteria]\nmin_laps = -2\n')
    suite2 = write(tmp_path, "suite2.toml", 'scenarios = ["ok.toml", "bad.toml"]\n')
    with pytest.raises(ScenarioError) as info:
        scenarios.load_suite(suite2)
    assert str(tmp_path / "bad.toml") in str(info.value) and "criteria.min_laps" in str(info.value)
    dup = write(tmp_path, "dup.toml", 'scenarios = ["ok.toml", "ok.toml"]\n')
    with pytest.raises(ScenarioError, match="listed twice"):
        scenarios.load_suite(dup)


def test_cli_reports_bad_files_and_names_without_traceback(tmp_path, capsys):
    p = write(tmp_path, "broken.toml", 'description = "x"\n[env]\nid = "scenario/racetrack-v0"\n[criteria]\nmin_laps = "one"\n')
    assert main(["regress", "--suite", str(p)]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and "criteria.min_laps" in err and "Traceback" not in err
    assert main(["regress", "--suite", "no-such-suite"]) == 2
    assert "unknown suite 'no-such-suite'" in capsys.readouterr().err


def test_listing_prints_every_scenario_with_its_description(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for s in scenarios.list_scenarios():
        line = next(l for l in out.splitlines() if l.split() and l.split()[0] == s.name)
        assert s.description in line


@pytest.mark.parametrize(
    "env_text, field, problem",
    [
        ('track = "ovall"', "env.track", "unknown built-in track"),
        ('track = "oval"\nobstacles = [{s = 10.0, offset = 0.0, length = -1.0, width = 1.0}]', "env.obstacles", "length"),
        ('track = "oval"\nobstacles = [{s = 10.0, size = 2.0}]', "env.obstacles", "size"),
        ('track = "oval"\nstart = {x = 1.0}', "env.start", "missing 'y'"),
        ('track = "oval"\nnum_rays = 0', "env.num_rays", "must be >= 1"),
    ],
)
def test_drivesim_settings_are_checked_with_the_file_named(tmp_path, env_text, field, problem):
    p = write(tmp_path, "world.toml", f'description = "x"\n[env]\n{env_text}\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert info.value.field == field and str(p) in str(info.value) and problem in str(info.value)


def test_track_path_is_relative_to_the_scenario_file(tmp_path):
    import drivesim

    src = drivesim.tracks.TRACK_DIR / "oval.toml" if hasattr(drivesim.tracks, "TRACK_DIR") else None
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "mine.toml").write_text(src.read_text())
    sc = load_scenario(write(tmp_path, "s.toml", 'description = "x"\n[env]\ntrack = "t/mine.toml"\n'))
    assert sc.env_kwargs["track"] == str((tmp_path / "t" / "mine.toml").resolve())
    env = scenarios.make(sc)
    obs, info = env.reset(seed=0)
    assert info["track"] == "oval"
    env.close()


def test_every_drivesim_scenario_is_a_gymnasium_id_with_its_settings():
    import gymnasium as gym

    for sc in scenarios.list_scenarios("drivesim"):
        gym_id, kwargs = scenarios.resolve_env(sc.name)
        assert gym_id == "drivesim:drivesim/Track-v0"
        env = gym.make(f"scenarios:scenario/{sc.name}-v0")
        try:
            cfg = env.unwrapped.config
            for key, value in kwargs.items():
                if key not in ("track", "obstacles", "start"):
                    got = getattr(cfg, key)
                    assert (list(got) if isinstance(got, tuple) else got) == value, (sc.name, key)
            if "obstacles" in kwargs:
                assert len(env.unwrapped.obstacles) >= len(kwargs["obstacles"])
            obs, info = env.reset(seed=0)
            assert env.observation_space.contains(obs)
        finally:
            env.close()
    slalom = gym.make("scenarios:scenario/slalom-v0", friction=0.7)  # keyword arguments still override
    assert slalom.unwrapped.config.friction == 0.7
    slalom.close()


def test_suite_level_seeds_tolerances_and_stop_after_laps(tmp_path):
    write(tmp_path, "a.toml", GOOD)
    write(tmp_path, "b.toml", 'description = "x"\nstop_after_laps = 2\n[env]\ntrack = "oval"\n[criteria]\nmin_laps = 1\n')
    s = write(tmp_path, "s.toml", 'scenarios = ["a.toml", "b.toml", "lap-oval"]\nseeds = [7]\n'
                                   '[tolerances]\nlap_time = {rel = 0.5}\nprogress = 3.0\n')
    suite = scenarios.load_suite(s)
    assert [sc.seeds for sc in suite.scenarios] == [(7,), (7,), (7,)]
    assert suite.tolerance(suite.scenarios[0], "lap_time") == {"abs": 0.25, "rel": 0.5}
    assert suite.tolerance(suite.scenarios[0], "progress")["abs"] == 3.0
    assert suite.scenarios[1].stop_after_laps == 2
    assert scenarios.get_scenario("lap-oval").stop_after_laps == 1  # defaults to criteria.min_laps
    bad = write(tmp_path, "bad.toml", 'scenarios = ["a.toml"]\n[tolerances]\nlaptime = 1.0\n')
    with pytest.raises(ScenarioError, match="tolerances.laptime.*did you mean 'lap_time'"):
        scenarios.load_suite(bad)


def test_one_name_in_every_form():
    for form in ("racetrack", "scenario:racetrack", "scenario/racetrack-v0", "scenarios:scenario/racetrack-v0"):
        assert scenarios.get_scenario(form).name == "racetrack"
        assert scenarios.resolve_env(form) == ("scenarios:scenario/racetrack-v0", {})
        assert scenarios.load_suite(form).scenarios[0].name == "racetrack"
