"""drivesim regress --report (scenarios/html_report.py), its clips and pictures, and --repeat."""

import json
import os
import re
import textwrap
from pathlib import Path

import cv2
import pytest

import scenarios
from drivesim_cli import main
from scenarios import Driver
from scenarios.html_report import ReportError, check_report_dir, sweep_grids, write_report
from scenarios.repeat import repeat_summary, run_repeated
from scenarios.runner import RunResult, SuiteResult, run_suite

CRASH = """
    description = "a generated track: the random driver hits a wall"
    seeds = [0]
    [env]
    track = "random:1000001"
    max_steps = 900
    [criteria]
    min_laps = 1
    max_collisions = 0
"""
OVAL = """
    description = "a short drive on the oval"
    seeds = [0]
    [env]
    track = "oval"
    max_steps = 120
    [criteria]
    max_collisions = 0
"""


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the CLI writes its default JSON under ./runs/


@pytest.fixture
def small_suite(tmp_path):
    (tmp_path / "crash.toml").write_text(textwrap.dedent(CRASH))
    (tmp_path / "oval.toml").write_text(textwrap.dedent(OVAL))
    p = tmp_path / "suite.toml"
    p.write_text('name = "small"\nscenarios = ["crash.toml", "oval.toml"]\n')
    return p


def frames(path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def test_report_has_a_row_a_picture_per_run_and_clips_of_the_failing_ones(small_suite, tmp_path):
    out = tmp_path / "rep"
    rc = main(["regress", "--suite", str(small_suite), "--driver", "random", "--workers", "1", "-q",
               "--report", str(out)])
    assert rc == 1
    page = (out / "index.html").read_text()
    data = json.loads((out / "report.json").read_text())
    assert len(re.findall(r'<tr class="run"', page)) == len(data["runs"]) == 2
    assets = data["report"]["assets"]
    crash, oval = assets["crash/seed=0"], assets["oval/seed=0"]
    for a in (crash, oval):
        assert (out / a["image"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the random driver fails the crash scenario (clip around the collision), passes the short drive (no clip)
    assert "clip" in crash and "clip" not in oval
    w = crash["clip_window"]
    assert w["why"] == "first collision" and w["end"] - w["start"] <= 5.0 + 1e-6 and w["how"] == "pose replay"
    assert frames(out / crash["clip"]) == w["frames"] > 10
    # every asset is a relative path under the report
    for src in re.findall(r'(?:src|href)="([^"#]+)"', page):
        assert not os.path.isabs(src) and "://" not in src and (out / src).exists(), src
    assert "first collision" in page and "git revision" in page
    assert sum(f.stat().st_size for f in out.rglob("*")) < 500_000


def test_clips_all_records_every_run_and_none_records_none(small_suite, tmp_path):
    suite = scenarios.load_suite(small_suite)
    result = run_suite(suite, "reference", record=True)
    every = write_report(tmp_path / "all", result, suite, "reference", clips="all")
    assert every["clips"] == 2 and every["images"] == 2
    data = json.loads((tmp_path / "all" / "report.json").read_text())
    assert all(a["clip_window"]["why"] == "end of the run" for a in data["report"]["assets"].values())
    assert write_report(tmp_path / "none", result, suite, "reference", clips="none")["clips"] == 0


def test_bad_report_paths_are_refused_before_any_run(small_suite, tmp_path, capsys):
    a_file = tmp_path / "taken"
    a_file.write_text("not a directory")
    for bad, why in ((a_file, "is a file"), (a_file / "sub", "is a file"), (Path("/proc/drivesim-report"), "cannot write")):
        with pytest.raises(ReportError, match=why):
            check_report_dir(bad)
        rc = main(["regress", "--suite", str(small_suite), "--driver", "random", "--workers", "1", "--report", str(bad)])
        assert rc == 2
        captured = capsys.readouterr()
        assert why in captured.err and "[1/" not in captured.err  # refused before the first run
    assert a_file.read_text() == "not a directory"


def test_an_existing_report_is_replaced_only_once_the_new_one_is_complete(small_suite, tmp_path, monkeypatch):
    suite = scenarios.load_suite(small_suite)
    result = run_suite(suite, "random", record=True)
    out = tmp_path / "rep"
    out.mkdir()
    (out / "index.html").write_text("the previous report")

    import scenarios.html_report as hr

    def broken(*args, **kwargs):
        raise RuntimeError("interrupted half-way")

    monkeypatch.setattr(hr, "build_assets", broken)
    with pytest.raises(RuntimeError):
        write_report(out, result, suite, "random")
    assert (out / "index.html").read_text() == "the previous report"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no half-built leftovers
    monkeypatch.undo()
    write_report(out, result, suite, "random")
    assert "the previous report" not in (out / "index.html").read_text()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


_calls = {"n": 0}


def _drifting_policy(env):
    """A policy that changes between repeats: what nondeterminism looks like."""
    _calls["n"] += 1
    bias = 0.1 * _calls["n"]
    return lambda obs: [bias, 1.0]


def test_repeat_flags_nondeterminism_naming_the_run(small_suite):
    suite = scenarios.load_suite(small_suite)
    same = run_repeated(suite, "random", repeat=3)
    assert same.repeat["nondeterministic"] == [] and same.repeat["k"] == 3
    assert all(len(set(r.repeat["hashes"])) == 1 for r in same.runs)
    drift = run_repeated(suite, Driver("drift", _drifting_policy), repeat=2)
    assert set(drift.repeat["nondeterministic"]) == {"crash/seed=0", "oval/seed=0"}
    assert all(r.verdict == "NONDETERMINISTIC" and r.failed for r in drift.runs)
    assert any("nondeterministic: crash/seed=0" in n for n in drift.notes)


def test_pass_rate_and_flaky_scenarios():
    def run(name, seed, status):
        return RunResult(scenario=name, seed=seed, driver="d", status=status, trajectory_hash=f"{name}{seed}")

    runs = {"grip/seed=0": [run("grip", 0, "pass")] * 2, "grip/seed=1": [run("grip", 1, "fail")] * 2,
            "oval/seed=0": [run("oval", 0, "pass")] * 2, "ice/seed=0": [run("ice", 0, "fail")] * 2}
    s = repeat_summary(2, runs)
    assert s["scenarios"]["grip"] == {"runs": 4, "passed": 2, "pass_rate": 0.5, "flaky": True}
    assert not s["scenarios"]["oval"]["flaky"] and not s["scenarios"]["ice"]["flaky"]
    assert s["flaky"] == ["grip"] and s["nondeterministic"] == []
    from types import SimpleNamespace

    from scenarios.html_report import render_html

    result = SuiteResult(suite="s", driver="d", runs=[rs[0] for rs in runs.values()])
    page = render_html(result, SimpleNamespace(scenarios=()), {}, None, {"build_seconds": 0.0, "created": "now", "repeat": s})
    assert "<h2>Repeats (2 per run)</h2>" in page
    assert '<td>grip</td><td class="num">2/4</td><td class="num">50%</td><td class="warn">flaky</td>' in page


def test_sweep_grid_from_run_names():
    runs = [RunResult(scenario=f"grip[friction={f},traffic={t}]", seed=0, driver="d",
                      status="pass" if f > 0.4 else "fail") for f in (0.3, 0.5) for t in (0, 4)]
    result = SuiteResult(suite="s", driver="d", runs=runs)
    (grid,) = sweep_grids(result)
    assert grid["base"] == "grip" and grid["rows"] == ("friction", ["0.3", "0.5"]) and grid["cols"] == ("traffic", ["0", "4"])
    assert [r.status for r in grid["cells"][("0.3", "4", "")]] == ["fail"]
