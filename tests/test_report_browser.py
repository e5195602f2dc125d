"""The HTML report in a real browser: Debian's chromium (installed by .ci/run for the tests
only), driven by Playwright on that system browser. Skipped, saying why, where it is absent."""

import json
import os
import textwrap

import pytest

import scenarios
from scenarios.html_report import write_report
from scenarios.runner import run_suite

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM),
                                reason=f"{CHROMIUM} is absent (apt-get install chromium; .ci/run installs it)")

ROUNDABOUT = """
    description = "highway-env roundabout, short"
    seeds = [0]
    [env]
    id = "scenario/roundabout-v0"
    [criteria]
    max_collisions = 0
"""


def test_report_loads_plays_and_shows_in_chromium(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    (tmp_path / "roundabout.toml").write_text(textwrap.dedent(ROUNDABOUT))
    (tmp_path / "suite.toml").write_text('name = "browser"\nscenarios = ["lap-generated", "roundabout.toml", "lap-oval"]\n'
                                         'seeds = [0]\n')
    suite = scenarios.load_suite(tmp_path / "suite.toml")
    result = run_suite(suite, "random", record=True)
    out = tmp_path / "report"
    write_report(out, result, suite, "random", clips="all")
    expected_rows = len(json.loads((out / "report.json").read_text())["runs"])

    with sync_api.sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=CHROMIUM,
                                                        args=ARGS, headless=True)
        try:
            page = context.new_page()
            errors = []
            page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
            page.on("pageerror", lambda err: errors.append(str(err)))
            page.goto((out / "index.html").as_uri())
            page.wait_for_load_state("load")
            assert page.locator("tr.run").count() == expected_rows == 3
            videos = page.locator("video")
            assert videos.count() == 3
            page.wait_for_function("Array.from(document.querySelectorAll('video')).every(v => v.readyState >= 2)",
                                   timeout=30_000)
            states = page.evaluate("Array.from(document.querySelectorAll('video'))"
                                   ".map(v => ({ready: v.readyState, duration: v.duration, error: v.error && v.error.code}))")
            assert all(s["ready"] >= 2 and s["duration"] > 0 and s["error"] is None for s in states), states
            widths = page.evaluate("Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
            assert len(widths) == 3 and all(w > 0 for w in widths), widths
            page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
            assert errors == []
        finally:
            context.close()
    assert (tmp_path / "report.png").stat().st_size > 10_000
