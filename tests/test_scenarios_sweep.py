"""[sweep] tables (scenarios/sweep.py): expansion into named runs, the report's grid, bad input."""

import json
import textwrap

import pytest

import scenarios
from drivesim_cli import main
from scenarios.sweep import expand

SWEPT = """
    description = "grip and sensor noise on a short drive"
    seeds = [0]
    [env]
    track = "oval"
    max_steps = 200
    [criteria]
    min_progress = 60.0
    [sweep]
    friction = [0.3, 1.0]
    sensor_noise = [0.0, 0.2]
"""


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def write(tmp_path, text, name="swept.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_a_sweep_expands_into_named_runs_with_their_settings(tmp_path):
    p = write(tmp_path, SWEPT)
    base = scenarios.load_scenario(p)
    assert base.env_kwargs["track"] == "oval" and "friction" not in base.env_kwargs  # [env] as written
    runs = expand(base)
    assert [r.name for r in runs] == ["swept[friction=0.3,sensor_noise=0.0]", "swept[friction=0.3,sensor_noise=0.2]",
                                      "swept[friction=1.0,sensor_noise=0.0]", "swept[friction=1.0,sensor_noise=0.2]"]
    assert runs[1].env_kwargs == {"track": "oval", "max_steps": 200, "friction": 0.3, "sensor_noise": 0.2}
    assert dict(runs[1].params) == {"friction": 0.3, "sensor_noise": 0.2}
    suite = scenarios.load_suite(p)  # a swept scenario file is a suite of its runs
    assert [sc.name for sc in suite.scenarios] == [r.name for r in runs]
    (tmp_path / "suite.toml").write_text('name = "s"\nscenarios = ["swept.toml", "lap-oval"]\n')
    assert len(scenarios.load_suite(tmp_path / "suite.toml").scenarios) == 5


def test_regress_runs_a_sweep_and_the_report_shows_its_grid(tmp_path):
    p = write(tmp_path, SWEPT)
    rc = main(["regress", "--suite", str(p), "--driver", "reference", "--workers", "1", "-q",
               "--json", str(tmp_path / "r.json"), "--report", str(tmp_path / "rep"), "--clips", "none"])
    runs = json.loads((tmp_path / "r.json").read_text())["runs"]
    assert sorted(r["scenario"] for r in runs) == sorted(r.name for r in expand(scenarios.load_scenario(p)))
    assert rc == (1 if any(r["failed"] for r in runs) else 0)
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "<h2>Sweeps</h2>" in page and "friction \\ sensor_noise" in page
    assert page.count("pass</td>") == 4  # one cell per combination


@pytest.mark.parametrize("sweep, field, problem", [
    ("frition = [0.3, 0.5]", "sweep.frition", "unknown parameter"),
    ("friction = []", "sweep.friction", "empty list"),
    ('friction = [0.3, "wet"]', "sweep.friction[1]", "'wet': must be a number"),
    ("friction = 0.3", "sweep.friction", "expected a list"),
    ("max_steps = [100, -5]", "sweep.max_steps[1]", "-5: "),
])
def test_bad_sweeps_are_refused_naming_the_parameter(tmp_path, capsys, sweep, field, problem):
    text = SWEPT.split("[sweep]")[0] + "[sweep]\n" + sweep + "\n"
    p = write(tmp_path, text)
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load_scenario(p)
    assert err.value.field == field and problem in err.value.problem, str(err.value)
    assert main(["regress", "--suite", str(p), "--driver", "reference", "-q"]) == 2
    assert field in capsys.readouterr().err
