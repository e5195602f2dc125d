"""issue 9: `drivesim regress` never loses a baseline and refuses bad baselines and paths up front."""

import json
import os
import textwrap

import pytest

from drivesim_cli import main

from cli_run import TINY

SHORT = """
    description = "the first 60 steps of the oval"
    seeds = [0, 1]
    max_steps = 60
    [env]
    track = "oval"
    [criteria]
    min_progress = 20.0
"""


@pytest.fixture
def suite(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "short.toml").write_text(textwrap.dedent(SHORT))
    path = tmp_path / "suite.toml"
    path.write_text('name = "tiny"\nscenarios = ["short.toml"]\nbaseline = "baseline.json"\n')
    return path


def regress(capsys, *argv):
    code = main(["regress", *argv, "--workers", "1", "-q"])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_update_baseline_with_failing_runs_or_another_driver_leaves_it_byte_identical(suite, tmp_path, capsys):
    base = tmp_path / "baseline.json"
    assert regress(capsys, "--suite", str(suite), "--update-baseline")[0] == 0
    before = base.read_bytes()
    # the zero driver fails every run: refused before running (another driver), exit 2
    code, _, err = regress(capsys, "--suite", str(suite), "--driver", "zero", "--update-baseline")
    assert code == 2 and "recorded with driver 'reference'" in err and "--force" in err
    assert base.read_bytes() == before
    # the same driver name with failing runs: the suite runs, nothing is written, exit 1
    (tmp_path / "short.toml").write_text(textwrap.dedent(SHORT).replace("min_progress = 20.0", "min_progress = 1e6"))
    code, out, _ = regress(capsys, "--suite", str(suite), "--update-baseline")
    assert code == 1 and "NOT updated" in out and "short/seed=0 failed its criteria" in out
    assert base.read_bytes() == before


def test_force_replaces_and_says_what_it_replaces(suite, tmp_path, capsys):
    base = tmp_path / "baseline.json"
    assert regress(capsys, "--suite", str(suite), "--update-baseline")[0] == 0
    code, _, err = regress(capsys, "--suite", str(suite), "--driver", "zero", "--update-baseline", "--force")
    assert code == 1  # the runs still fail their criteria
    assert "driver 'reference'" in err and "short/seed=0: status pass -> fail" in err
    assert json.loads(base.read_text())["driver"] == "zero"


_made = []


def _reference_but_the_second_run_errors(env):
    import drivesim

    _made.append(env)
    if len(_made) == 2:
        raise RuntimeError("the policy crashed")
    return drivesim.ReferenceDriver(env)


def test_an_erroring_run_does_not_delete_its_entry(suite, tmp_path, capsys):
    import scenarios
    from scenarios.baseline import load_baseline
    from drivesim_cli.regress import _update_baseline

    base = tmp_path / "baseline.json"
    assert regress(capsys, "--suite", str(suite), "--update-baseline")[0] == 0
    before = base.read_bytes()
    result = scenarios.run_suite(scenarios.load_suite(suite), scenarios.Driver("reference", _reference_but_the_second_run_errors))
    assert [r.status for r in result.runs] == ["pass", "error"]
    assert not _update_baseline(str(base), result, load_baseline(base), force=False)
    assert base.read_bytes() == before and "short/seed=1 errored" in result.notes[-1]


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["runs"]["short/seed=0"].__setitem__("metrics", [1, 2]), "runs.short/seed=0.metrics"),
    (lambda d: d["runs"]["short/seed=0"]["metrics"].__setitem__("progress", "far"), "runs.short/seed=0.metrics.progress"),
    (lambda d: d["runs"]["short/seed=0"].__setitem__("status", 3), "runs.short/seed=0.status"),
    (lambda d: d["runs"].__setitem__("short/seed=1", "pass"), "runs.short/seed=1"),
])
def test_a_baseline_with_wrong_types_is_refused_before_running(suite, tmp_path, capsys, mutate, field):
    base = tmp_path / "baseline.json"
    assert regress(capsys, "--suite", str(suite), "--update-baseline")[0] == 0
    data = json.loads(base.read_text())
    mutate(data)
    base.write_text(json.dumps(data))
    (tmp_path / "runs" / "regress" / "tiny.reference.json").unlink()
    code, _, err = regress(capsys, "--suite", str(suite))
    assert code == 2 and f"field '{field}'" in err and "Traceback" not in err
    assert not (tmp_path / "runs" / "regress" / "tiny.reference.json").exists()  # refused before running


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_a_baseline_holding_nan_or_infinity_is_refused(suite, tmp_path, capsys, value):
    base = tmp_path / "baseline.json"
    assert regress(capsys, "--suite", str(suite), "--update-baseline")[0] == 0
    text = json.dumps(json.loads(base.read_text()))
    old = json.loads(text)["runs"]["short/seed=0"]["metrics"]["progress"]
    base.write_text(text.replace(f'"progress": {json.dumps(old)}', f'"progress": {value}', 1))
    code, _, err = regress(capsys, "--suite", str(suite))
    assert code == 2 and "Traceback" not in err
    assert "progress" in err or value.lstrip("-") in err


def test_unwritable_baseline_paths_are_refused_before_running(suite, tmp_path, capsys):
    (tmp_path / "a-file").write_text("x")
    (tmp_path / "a-dir").mkdir()
    for path, message in ((tmp_path / "a-dir", "is a directory"), (tmp_path / "a-file" / "b.json", "is a file"),
                          ("/proc/drivesim-baseline.json", "cannot write")):
        code, _, err = regress(capsys, "--suite", str(suite), "--update-baseline", "--baseline", str(path))
        assert code == 2 and message in err and "--baseline" in err, err
    assert not (tmp_path / "runs").exists()  # nothing ran


def test_rewritten_baselines_and_reports_respect_the_umask(suite, tmp_path, capsys):
    old = os.umask(0o022)
    try:
        assert regress(capsys, "--suite", str(suite), "--update-baseline", "--json", str(tmp_path / "r.json"))[0] == 0
    finally:
        os.umask(old)
    for name in ("baseline.json", "r.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name


def _dies_on_hairpins(env):
    import drivesim

    if env.unwrapped.track.name == "hairpins":
        os._exit(3)  # as a segfault in native code would: no exception, the process is gone
    return drivesim.ReferenceDriver(env)


def test_a_worker_process_that_dies_is_one_error_and_the_suite_goes_on(suite, tmp_path):
    import scenarios

    (tmp_path / "dies.toml").write_text(textwrap.dedent(SHORT).replace('"oval"', '"hairpins"').replace("[0, 1]", "[0]"))
    (tmp_path / "suite.toml").write_text('name = "tiny"\nscenarios = ["short.toml", "dies.toml"]\n')
    result = scenarios.run_suite(scenarios.load_suite(tmp_path / "suite.toml"),
                                 scenarios.Driver("reference", _dies_on_hairpins), workers=2)
    verdicts = {r.key: r.verdict for r in result.runs}
    assert verdicts == {"short/seed=0": "PASS", "short/seed=1": "PASS", "dies/seed=0": "ERROR"}
    assert "worker process" in result.runs[-1].error


MIXED = 'name = "mixed"\nscenarios = ["lap-oval", "racetrack"]\n'


def test_a_driver_that_cannot_drive_a_scenario_skips_it_as_not_applicable(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mixed.toml").write_text(MIXED)
    code, out, _ = regress(capsys, "--suite", str(tmp_path / "mixed.toml"), "--checkpoint", "pretrained",
                           "--junit", str(tmp_path / "j.xml"))
    assert code == 0, out
    assert "racetrack  0     N/A" in out and "not applicable (1 run(s) skipped" in out and "racetrack" in out.split("not applicable")[1]
    report = json.loads((tmp_path / "runs" / "regress" / "mixed.pretrained.json").read_text())
    assert report["counts"]["N/A"] == 1 and report["passed"]
    assert 'skipped="1"' in (tmp_path / "j.xml").read_text()


def test_a_checkpoint_that_fits_no_scenario_is_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mixed.toml").write_text(MIXED)
    assert main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "64", "--out", str(tmp_path / "cp"),
                 "--no-progress", "--no-tensorboard", "--set", "n_steps=32", "--set", "batch_size=32"]) == 0
    capsys.readouterr()
    code, _, err = regress(capsys, "--suite", str(tmp_path / "mixed.toml"), "--checkpoint", str(tmp_path / "cp"))
    assert code == 2 and "can drive no scenario of suite 'mixed'" in err and "does not match" in err


def test_a_checkpoint_trained_with_extra_readings_gets_them_in_every_drivesim_scenario(tmp_path, capsys, monkeypatch):
    import agents

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mixed.toml").write_text(MIXED)
    assert main(["train", "--env", "drivesim/Track-v0", "--algo", "hybrid", "--steps", "64", "--out", str(tmp_path / "cp"),
                 "--env-kwargs", '{"track": "oval", "observe_motion": true}', *TINY]) == 0
    assert agents.load_policy(tmp_path / "cp").observation_space.shape == (23,)
    capsys.readouterr()
    code, out, _ = regress(capsys, "--suite", str(tmp_path / "mixed.toml"), "--checkpoint", str(tmp_path / "cp"))
    report = json.loads((tmp_path / "runs" / "regress" / "mixed.checkpoint.json").read_text())
    assert report["counts"].get("ERROR", 0) == 0 and report["counts"]["N/A"] == 1, out  # racetrack: highway-env
    oval = [r for r in report["runs"] if r["scenario"] == "lap-oval"]
    assert len(oval) == 3 and all(r["status"] in ("pass", "fail") and r["metrics"]["steps"] > 0 for r in oval)
    # eval with other settings keeps the readings the checkpoint needs
    assert main(["eval", "--checkpoint", str(tmp_path / "cp"), "--episodes", "1", "--env-kwargs", '{"track": "hairpins"}',
                 "--json", str(tmp_path / "e.json")]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["env_kwargs"] == {"observe_motion": True, "track": "hairpins"}
    # a reading that keeps the observation's shape, changed: refused by name rather than driven blind
    capsys.readouterr()
    assert main(["eval", "--checkpoint", str(tmp_path / "cp"), "--episodes", "1",
                 "--env-kwargs", '{"track": "hairpins", "ray_layout": "forward"}']) == 2
    assert "trained with ray_layout='uniform', but the env has ray_layout='forward'" in capsys.readouterr().err


def test_an_ensemble_of_checkpoints_drives_as_one_and_its_members_must_share_their_readings(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "oval.toml").write_text('name = "oval"\nscenarios = ["lap-oval"]\n')
    for name, kwargs in (("a", '{"track": "oval"}'), ("b", '{"track": "oval", "observe_motion": true}')):
        assert main(["train", "--env", "drivesim/Track-v0", "--algo", "hybrid", "--steps", "64", "--out",
                     str(tmp_path / name), "--env-kwargs", kwargs, *TINY]) == 0
    capsys.readouterr()
    a = str(tmp_path / "a")
    assert regress(capsys, "--suite", str(tmp_path / "oval.toml"), "--checkpoint", a)[0] in (0, 1)
    single = json.loads((tmp_path / "runs" / "regress" / "oval.checkpoint.json").read_text())
    # the mean of a checkpoint's action with itself is its action: the same runs, step for step
    assert regress(capsys, "--suite", str(tmp_path / "oval.toml"), "--checkpoint", f"{a},{a}")[0] in (0, 1)
    both = json.loads((tmp_path / "runs" / "regress" / "oval.ensemble.json").read_text())
    assert [r["metrics"] for r in both["runs"]] == [r["metrics"] for r in single["runs"]]
    assert all(r["metrics"]["steps"] > 0 for r in both["runs"])
    # members that see different observations cannot be averaged: refused by name, before any run
    code, _, err = regress(capsys, "--suite", str(tmp_path / "oval.toml"), "--checkpoint", f"{a},{tmp_path / 'b'}")
    assert code == 2 and "was trained with other readings" in err and "observe_motion" in err
    code, _, err = regress(capsys, "--suite", str(tmp_path / "oval.toml"), "--checkpoint", f"{a},")
    assert code == 2 and "names an empty checkpoint" in err
