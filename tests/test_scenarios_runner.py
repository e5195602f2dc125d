"""The regression runner: criteria, baselines, trajectory hashes, reports, exit status, pytest helper."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import pytest

import scenarios
from drivesim_cli import main
from scenarios import Driver
from scenarios.baseline import load_baseline, write_baseline
from scenarios.runner import run_scenario, run_suite

OVAL = """
    description = "a lap of the oval"
    seeds = [0, 1]
    [env]
    track = "oval"
    max_steps = 1200
    [criteria]
    min_laps = 1
    max_collisions = 0
    max_lap_time = 42.0
    min_clearance = 1.0
"""
GENERATED = """
    description = "a lap of a generated track"
    seeds = [3]
    [env]
    track = "random:1000001"
    max_steps = 1200
    [criteria]
    min_laps = 1
    max_collisions = 0
"""
RACETRACK = """
    description = "highway-env racetrack, shortened"
    seeds = [0]
    [env]
    id = "scenario/racetrack-v0"
    config = {duration = 20}
    [criteria]
    max_collisions = 0
    min_progress = 100.0
"""


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the CLI writes its default JSON report under ./runs/


@pytest.fixture
def suite_file(tmp_path):
    for name, text in (("oval-lap", OVAL), ("gen-lap", GENERATED), ("race", RACETRACK)):
        (tmp_path / f"{name}.toml").write_text(textwrap.dedent(text))
    p = tmp_path / "suite.toml"
    p.write_text('name = "mini"\nscenarios = ["oval-lap.toml", "gen-lap.toml", "race.toml"]\n'
                 'baseline = "baseline.json"\n')
    return p


KEYS = ["oval-lap/seed=0", "oval-lap/seed=1", "gen-lap/seed=3", "race/seed=0"]


def test_passing_suite_passes_and_reports(suite_file, tmp_path, capsys):
    j, x = tmp_path / "out.json", tmp_path / "out.xml"
    rc = main(["regress", "--suite", str(suite_file), "--driver", "reference", "--workers", "2",
               "--json", str(j), "--junit", str(x), "-q"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "PASSED" in out
    for key in ("oval-lap", "gen-lap", "race"):
        assert key in out
    data = json.loads(j.read_text())
    assert data["passed"] is True and data["driver"] == "reference"
    assert [r["key"] for r in data["runs"]] == KEYS
    oval = data["runs"][0]["metrics"]
    assert oval["laps"] == 1 and oval["collisions"] == 0 and 30 < oval["lap_time"] < 42
    assert oval["min_clearance"] > 1.0 and oval["progress"] > 600 and oval["return"] > 50
    assert len(data["runs"][0]["trajectory_hash"]) == 64
    suite = ET.parse(x).getroot()
    assert suite.get("tests") == "4" and suite.get("failures") == "0" and suite.get("errors") == "0"
    assert len(suite.findall("testcase")) == 4


def test_worse_policy_fails_with_the_failing_scenarios_named(suite_file, tmp_path, capsys):
    x = tmp_path / "out.xml"
    rc = main(["regress", "--suite", str(suite_file), "--driver", "random", "--workers", "1", "--junit", str(x), "-q"])
    out = capsys.readouterr().out
    assert rc == 1
    report = json.loads((tmp_path / "runs" / "regress" / "mini.random.json").read_text())
    assert report["passed"] is False and {f["run"] for f in report["failures"]} == set(KEYS)
    failed_section = out.split("FAILED:")[1]
    for key in KEYS:
        assert key in failed_section
    assert "min_laps = 1: laps was 0" in failed_section
    assert "min_progress = 100.0" in failed_section
    cases = ET.parse(x).getroot().findall("testcase")
    assert all(c.find("failure") is not None for c in cases)
    assert "min_laps" in cases[0].find("failure").get("message")


def test_changed_trajectory_is_flagged_by_its_hash(suite_file, tmp_path):
    suite = scenarios.load_suite(suite_file)
    suite = dataclasses.replace(suite, scenarios=suite.scenarios[:1])  # the oval only
    base = run_suite(suite, "reference")
    write_baseline(tmp_path / "b.json", base)
    baseline = load_baseline(tmp_path / "b.json")
    same = run_suite(suite, "reference", baseline=baseline)
    assert same.passed and not any(r.regressions for r in same.runs)
    # a slightly different simulator: 0.5 % less grip. Every criterion and metric still passes ...
    changed = run_suite(suite, "reference", baseline=baseline, env_overrides={"friction": 0.995})
    for r in changed.runs:
        assert r.status == "pass" and not r.criteria_failures
        assert len(r.regressions) == 1 and r.regressions[0].startswith("trajectory hash changed"), r.regressions
        assert r.verdict == "REGRESSED"
    # ... so only the hash catches it, and the suite fails naming the runs
    assert not changed.passed
    assert [r.key for r in changed.failures] == ["oval-lap/seed=0", "oval-lap/seed=1"]
    from scenarios.report import format_table

    table = format_table(changed)
    assert "oval-lap/seed=1 [REGRESSED]: trajectory hash changed" in table
    assert "2 of them changed trajectory only" in table
    no_hash = run_suite(dataclasses.replace(suite, check_hash=False), "reference", baseline=baseline,
                        env_overrides={"friction": 0.995})
    assert no_hash.passed


def test_metric_regression_beyond_tolerance_is_named(suite_file, tmp_path, capsys):
    assert main(["regress", "--suite", str(suite_file), "--update-baseline", "--workers", "1", "-q"]) == 0
    path = tmp_path / "baseline.json"
    data = json.loads(path.read_text())
    data["runs"]["oval-lap/seed=1"]["metrics"]["lap_time"] -= 5.0  # the baseline was 5 s faster
    data["runs"]["race/seed=0"]["trajectory_hash"] = "0" * 64
    path.write_text(json.dumps(data))
    capsys.readouterr()
    rc = main(["regress", "--suite", str(suite_file), "--workers", "1", "-q"])
    out = capsys.readouterr().out
    assert rc == 1
    failed = out.split("FAILED:")[1]
    assert "oval-lap/seed=1 [REGRESSED]: lap_time:" in failed
    assert "race/seed=0 [REGRESSED]: trajectory hash changed: 000000000000" in failed
    assert "oval-lap/seed=0" not in failed and "gen-lap" not in failed


def test_baseline_update_round_trip(suite_file, tmp_path, capsys, monkeypatch):
    path = tmp_path / "baseline.json"
    assert not path.exists()
    assert main(["regress", "--suite", str(suite_file), "--update-baseline", "-q", "--workers", "1",
                 "--json", str(tmp_path / "r.json")]) == 0
    data = load_baseline(path)
    assert data["driver"] == "reference" and data["suite"] == "mini"
    assert sorted(data["runs"]) == sorted(KEYS)
    result = json.loads((tmp_path / "r.json").read_text())
    for run in result["runs"]:
        assert data["runs"][run["key"]]["trajectory_hash"] == run["trajectory_hash"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp file left
    # comparing with it passes, and says it compared
    capsys.readouterr()
    assert main(["regress", "--suite", str(suite_file), "-q", "--workers", "1", "--json", str(tmp_path / "r2.json")]) == 0
    assert json.loads((tmp_path / "r2.json").read_text())["baseline"] == str(path)
    # an update that fails half-way leaves the old baseline intact
    before = path.read_text()
    import drivesim.atomic

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(drivesim.atomic.os, "replace", boom)
    suite = scenarios.load_suite(suite_file)
    with pytest.raises(OSError):
        write_baseline(path, run_suite(dataclasses.replace(suite, scenarios=suite.scenarios[:1]), "reference"))
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_baseline_of_another_driver_is_not_compared_but_criteria_still_apply(suite_file, capsys):
    assert main(["regress", "--suite", str(suite_file), "--update-baseline", "-q", "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["regress", "--suite", str(suite_file), "--driver", "zero", "-q", "--workers", "1"]) == 1
    out = capsys.readouterr().out
    assert "not compared for driver 'zero'" in out and "min_laps" in out


def test_parallel_runs_match_serial_runs_and_seeds_differ(suite_file):
    suite = scenarios.load_suite(suite_file)
    serial = run_suite(suite, "reference", workers=1)
    parallel = run_suite(suite, "reference", workers=2)
    assert [r.trajectory_hash for r in serial.runs] == [r.trajectory_hash for r in parallel.runs]
    assert [r.metrics for r in serial.runs] == [r.metrics for r in parallel.runs]
    assert serial.runs[0].trajectory_hash != serial.runs[1].trajectory_hash  # seeds 0 and 1


def test_expected_failures_and_errors(tmp_path):
    (tmp_path / "x.toml").write_text(textwrap.dedent(OVAL).replace("seeds = [0, 1]", 'seeds = [0]\nxfail = ["random", "reference"]'))
    suite = scenarios.load_suite(tmp_path / "x.toml")
    r = run_suite(suite, "random")
    assert r.passed and r.runs[0].verdict == "XFAIL" and r.runs[0].criteria_failures
    r = run_suite(suite, "reference")
    assert r.passed and r.runs[0].verdict == "XPASS"

    def broken(env):
        raise RuntimeError("no policy today")

    r = run_suite(suite, Driver("broken", broken))
    assert not r.passed and r.runs[0].verdict == "ERROR" and "no policy today" in r.runs[0].error
    # a custom factory env -> policy is a driver; its name decides xfail
    r = run_suite(suite, Driver("mine", lambda env: (lambda obs: [0.0, 0.0])))
    assert not r.passed and r.runs[0].verdict == "FAIL"


def test_checkpoint_errors_are_clear(tmp_path, capsys):
    assert main(["regress", "--suite", "lap-oval", "--checkpoint", str(tmp_path / "nope.pt")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["regress", "--suite", "lap-oval", "--checkpoint", str(bad)]) == 2
    assert "cannot load" in capsys.readouterr().err or "not available" in capsys.readouterr().err


def test_pytest_helper_is_one_line_in_a_users_test_run(tmp_path):
    (tmp_path / "oval-lap.toml").write_text(textwrap.dedent(OVAL).replace("seeds = [0, 1]", "seeds = [0]"))
    (tmp_path / "s.toml").write_text('scenarios = ["oval-lap.toml", "lap-generated"]\n')
    (tmp_path / "test_user.py").write_text(textwrap.dedent(f"""
        import scenarios
        test_good = scenarios.pytest_suite({str(tmp_path / 's.toml')!r}, driver="reference", scenarios=["oval-lap"])
        test_bad = scenarios.pytest_suite({str(tmp_path / 's.toml')!r}, driver="zero")
    """))
    env = {**os.environ, "PYTHONPATH": ROOT}
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                          str(tmp_path / "test_user.py")], capture_output=True, text=True, cwd=tmp_path, env=env,
                         timeout=300)
    text = out.stdout + out.stderr
    assert out.returncode == 1, text
    assert "1 passed" in text and "2 failed" in text
    assert "test_bad[oval-lap]" in text and "test_bad[lap-generated]" in text
    assert "min_laps = 1: laps was 0" in text


def test_shipped_suite_reference_passes_and_random_fails():
    suite = scenarios.load_suite("builtin")
    names = {sc.name for sc in suite.scenarios}
    import drivesim

    for track in drivesim.list_tracks():  # every shipped track is driven
        assert any(sc.env_kwargs.get("track") == track for sc in suite.scenarios), track
    assert {"slalom", "hairpin-at-speed", "low-grip", "noisy-sensors", "narrow"} <= names
    assert {"highway", "merge", "roundabout", "intersection", "racetrack"} <= names
    ref = run_suite(suite, "reference", workers=1)
    assert ref.passed, [(r.key, r.reasons()) for r in ref.failures]
    meant = [r for r in ref.runs if "reference" not in suite_by_name(suite)[r.scenario].xfail]
    assert meant and all(r.verdict == "PASS" for r in meant)
    # the committed baseline covers every run, recorded with the reference driver
    base = load_baseline(suite.baseline)
    assert base["driver"] == "reference" and set(base["runs"]) == {r.key for r in ref.runs}
    one_seed = dataclasses.replace(suite, scenarios=tuple(dataclasses.replace(sc, seeds=sc.seeds[:1])
                                                          for sc in suite.scenarios))
    rnd = run_suite(one_seed, "random", workers=1)
    assert not rnd.passed
    assert {r.scenario for r in rnd.failures} == names  # random fails every scenario


def suite_by_name(suite):
    return {sc.name: sc for sc in suite.scenarios}


def test_single_run_api():
    sc = scenarios.get_scenario("lap-oval")
    a = run_scenario(sc, 0, "reference")
    b = run_scenario(sc, 0, "reference")
    assert a.status == "pass" and a.trajectory_hash == b.trajectory_hash and a.metrics == b.metrics
