"""``drivesim regress --report DIR``: a static HTML report of a suite's result.

``DIR/index.html`` opens from ``file://`` with no server; every asset sits under ``DIR`` with
a relative path:

| file | what |
|---|---|
| ``index.html`` | the summary (counts, wall time, driver, git revision), one row per run (each criterion's value against its threshold, coloured; the change against the baseline), the pass/fail grid of every sweep, repeats (pass rate, flaky, nondeterministic), then each run's picture and clip |
| ``report.json`` | the suite's result (as ``--json``) plus each run's assets and clip window |
| ``img/RUN.png`` | the trajectory on the track map coloured by speed, the collision marked; speed and clearance along the run (:mod:`scenarios.report_figures`) |
| ``clips/RUN.mp4`` | H.264, the failing moment with a few seconds either side (:mod:`scenarios.clips`); failing or regressed runs, or every run with ``clips="all"`` |

The report is built in a temporary directory beside ``DIR`` and moved into place only when
complete: an existing report is replaced then, never left half-written.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from scenarios.baseline import write_json_atomic
from scenarios.metrics import GRADED_METRICS, WALL_MARGIN
from scenarios.runner import SuiteResult, _fmt
from scenarios.spec import CRITERIA, METRICS

CLIP_CHOICES = ("failing", "all", "none")
SWEEP_NAME = re.compile(r"^(?P<base>[^\[]+)\[(?P<params>.+)\]$")
UNITS = {"laps": "", "lap_time": "s", "collisions": "", "progress": "m", "min_clearance": "m", "return": "",
         "mean_speed": "m/s", "steps": "", **{k: "" if u == "1" else u for k, (u, _) in GRADED_METRICS.items()}}


class ReportError(ValueError):
    """The report directory cannot be used (it names the path and the problem)."""


def check_report_dir(path: str | os.PathLike) -> Path:
    """Refuse, before any run, a ``--report`` path that is a file or that cannot be written."""
    p = Path(path).expanduser().absolute()
    if p.exists() and not p.is_dir():
        raise ReportError(f"--report {path}: is a file, not a directory")
    ancestor = p.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ReportError(f"--report {path}: {ancestor} is a file, not a directory")
    try:
        probe = tempfile.mkdtemp(prefix=".report-probe-", dir=ancestor)
        os.rmdir(probe)
    except OSError as err:
        raise ReportError(f"--report {path}: cannot write in {ancestor}: {err.strerror or err}") from None
    return p


def git_revision(where: str | os.PathLike | None = None) -> str | None:
    """``abc1234`` (``-dirty`` with uncommitted changes) of the repository holding ``where``."""
    where = str(where or Path(__file__).resolve().parent)
    try:
        rev = subprocess.run(["git", "-C", where, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        if rev.returncode:
            return None
        dirty = subprocess.run(["git", "-C", where, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def run_id(run) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", f"{run.scenario}_seed-{run.seed}")


def wants_clip(run, clips: str) -> bool:
    return clips == "all" or (clips == "failing" and run.failed and run.trajectory is not None)


# -- assets (one task per run, in worker processes) ---------------------------------------

def _assets(task: tuple) -> dict[str, Any]:
    run, scenario, driver, root, clip, env_overrides = task
    from scenarios.clips import clip_window, failing_moment, make_clip
    from scenarios.report_figures import run_figure

    out: dict[str, Any] = {}
    if run.trajectory is None:
        return out
    rid = run_id(run)
    window = None
    try:
        if clip:
            window = make_clip(run, scenario, driver, Path(root) / "clips" / f"{rid}.mp4", env_overrides)
            out["clip"] = f"clips/{rid}.mp4"
            out["clip_window"] = {k: window[k] for k in ("start", "end", "moment", "why", "how", "frames", "fps")}
    except Exception as err:  # noqa: BLE001 - a clip that cannot be made is reported, not fatal
        out["clip_error"] = f"{type(err).__name__}: {err}"
        window = clip_window(run, scenario)
    moment = window["moment"] if window else (failing_moment(run, scenario)[0] if run.failed else None)
    run_figure(Path(root) / "img" / f"{rid}.png", run.trajectory, scenario.criteria, window, moment, WALL_MARGIN)
    out["image"] = f"img/{rid}.png"
    return out


def build_assets(result: SuiteResult, suite, root: Path, driver, clips: str = "failing", workers: int = 1,
                 env_overrides: dict | None = None) -> dict[str, dict]:
    by_name = {sc.name: sc for sc in suite.scenarios}
    (root / "img").mkdir(parents=True, exist_ok=True)
    (root / "clips").mkdir(parents=True, exist_ok=True)
    tasks = [(r, by_name[r.scenario], driver, str(root), wants_clip(r, clips), env_overrides) for r in result.runs]
    # one scenario's runs go to one worker, which then builds that scenario's world once
    groups: dict[str, list] = {}
    for t in tasks:
        groups.setdefault(t[0].scenario, []).append(t)
    if workers <= 1 or len(groups) <= 1:
        outs = [_assets(t) for t in tasks]
    else:
        import multiprocessing

        from scenarios.runner import _start_method, _worker_init

        method = _start_method()
        if method == "fork":  # forked workers inherit matplotlib and the figure, made once here
            from scenarios.report_figures import prepare

            prepare()
        ctx = multiprocessing.get_context(method)
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init) as pool:
            done = dict(zip(groups, pool.map(_assets_group, groups.values())))
        outs = [o for name in groups for o in done[name]]
        tasks = [t for name in groups for t in groups[name]]
    return {t[0].key: o for t, o in zip(tasks, outs)}


def _assets_group(tasks: list) -> list:
    return [_assets(t) for t in tasks]


# -- the page -----------------------------------------------------------------------------

CSS = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.5em;margin:0 0 .3em}h2{font-size:1.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 6px;vertical-align:top}
th{background:#f2f2f2;text-align:left}.num{text-align:right}
.PASS,.ok{background:#dff3df}.FAIL,.ERROR,.bad,.NONDETERMINISTIC{background:#f8d4d4}
.XFAIL{background:#eee}.XPASS,.REGRESSED,.warn{background:#fde9b8}
.crit{display:inline-block;margin:1px 2px;padding:0 4px;border-radius:3px;white-space:nowrap}
.delta{display:inline-block;margin:1px 2px;white-space:nowrap;color:#555}.delta.bad{color:#a00;background:none}
.counts span{display:inline-block;margin-right:.6em;padding:2px 8px;border-radius:4px}
section.run{border-top:1px solid #ddd;padding-top:.5em;margin-top:1em}
section.run img{max-width:100%;display:block}video{max-width:360px;display:block;margin-top:.4em}
.muted{color:#777}code{background:#f4f4f4;padding:0 3px}
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _criteria_cells(run, scenario) -> str:
    parts = []
    for crit, bound in (scenario.criteria if scenario else {}).items():
        metric, op, _ = CRITERIA[crit]
        value = run.metrics.get(metric)
        failed = any(f.startswith(f"{crit} =") for f in run.criteria_failures)
        unit = UNITS.get(metric, "")
        cls = "bad" if failed else "ok"
        parts.append(f'<span class="crit {cls}" title="{_e(crit)}">{_e(metric)} {_e(_fmt(value))} '
                     f'{"&ge;" if op == ">=" else "&le;"} {_e(_fmt(bound))}{(" " + unit) if unit else ""}</span>')
    return " ".join(parts) or '<span class="muted">none</span>'


def _baseline_cells(run, baseline: dict | None) -> str:
    if baseline is None:
        return '<span class="muted">no baseline</span>'
    entry = baseline.get("runs", {}).get(run.key)
    if entry is None:
        return '<span class="muted">not in the baseline</span>'
    parts = []
    regressed = {r.split(":")[0] for r in run.regressions}
    for metric in METRICS:
        b, now = entry.get("metrics", {}).get(metric), run.metrics.get(metric)
        if b is None or now is None or abs(float(now) - float(b)) < 1e-9:
            continue
        cls = "delta bad" if metric in regressed else "delta"
        parts.append(f'<span class="{cls}">{_e(metric)} {float(now) - float(b):+.3g}</span>')
    if entry.get("trajectory_hash") and entry["trajectory_hash"] != run.trajectory_hash:
        parts.append('<span class="delta bad">hash changed</span>' if "trajectory hash changed" in regressed
                     else '<span class="delta">hash changed</span>')
    return " ".join(parts) or '<span class="muted">unchanged</span>'


def _run_params(result: SuiteResult, suite) -> dict[str, tuple[str, dict[str, str]]]:
    """Scenario name -> (base name, {param: value as text}) of every swept run: from the
    suite's scenarios (``Scenario.params``), else parsed from names ``base[p=v,q=w]``."""
    from scenarios.sweep import format_value

    out = {}
    for sc in (suite.scenarios if suite is not None else ()):
        if getattr(sc, "params", ()):
            out[sc.name] = (sc.name.split("[", 1)[0], {k: format_value(v) for k, v in sc.params})
    for r in result.runs:
        m = SWEEP_NAME.match(r.scenario)
        if r.scenario not in out and m:
            out[r.scenario] = (m["base"], dict(kv.split("=", 1) for kv in m["params"].split(",")))
    return out


def sweep_grids(result: SuiteResult, suite=None) -> list[dict]:
    """Pass/fail grids of swept scenarios, one per swept scenario: rows and columns are its
    first two parameters' values (further parameters share a cell)."""
    groups: dict[str, list] = {}
    swept = _run_params(result, suite)
    for r in result.runs:
        if r.scenario in swept:
            base, params = swept[r.scenario]
            groups.setdefault(base, []).append((params, r))
    grids = []
    for base, items in groups.items():
        names = list(items[0][0])
        rows_p, cols_p = names[0], (names[1] if len(names) > 1 else None)
        rest = names[2:]

        def values(p):
            seen = []
            for params, _ in items:
                if params[p] not in seen:
                    seen.append(params[p])
            return seen

        cells: dict[tuple, list] = {}
        for params, r in items:
            key = (params[rows_p], params[cols_p] if cols_p else "", ",".join(f"{k}={params[k]}" for k in rest))
            cells.setdefault(key, []).append(r)
        grids.append({"base": base, "rows": (rows_p, values(rows_p)), "cols": (cols_p, values(cols_p) if cols_p else [""]),
                      "cells": cells, "rest": rest})
    return grids


def _sweep_html(result: SuiteResult, suite) -> str:
    out = []
    for g in sweep_grids(result, suite):
        rp, rvals = g["rows"]
        cp, cvals = g["cols"]
        out.append(f"<h3>{_e(g['base'])}</h3><table class='sweep'><tr><th>{_e(rp)} \\ {_e(cp or '')}</th>"
                   + "".join(f"<th>{_e(c)}</th>" for c in cvals) + "</tr>")
        for rv in rvals:
            out.append(f"<tr><th>{_e(rv)}</th>")
            for cv in cvals:
                runs = [r for (a, b, _), rs in g["cells"].items() if a == rv and b == cv for r in rs]
                ok = sum(not r.failed for r in runs)
                cls = "ok" if runs and ok == len(runs) else ("bad" if ok == 0 else "warn")
                out.append(f'<td class="{cls} num">{ok}/{len(runs)} pass</td>' if runs else "<td></td>")
            out.append("</tr>")
        out.append("</table>")
    return "".join(out)


def _repeat_html(repeat: dict | None) -> str:
    if not repeat:
        return ""
    rows = "".join(
        f'<tr><td>{_e(name)}</td><td class="num">{s["passed"]}/{s["runs"]}</td><td class="num">{s["pass_rate"]:.0%}</td>'
        f'<td class="{"warn" if s["flaky"] else ""}">{"flaky" if s["flaky"] else ""}</td></tr>'
        for name, s in repeat["scenarios"].items())
    nondet = "".join(f"<li class='bad'>{_e(n)}</li>" for n in repeat["nondeterministic"]) or "<li>none</li>"
    return (f"<h2>Repeats ({repeat['k']} per run)</h2><p>Runs whose repeats gave different trajectory hashes "
            f"(nondeterminism):</p><ul>{nondet}</ul><table><tr><th>scenario</th><th>passed</th><th>pass rate</th>"
            f"<th></th></tr>{rows}</table>")


def render_html(result: SuiteResult, suite, assets: dict, baseline: dict | None, info: dict) -> str:
    by_name = {sc.name: sc for sc in suite.scenarios}
    counts = {v: sum(r.verdict == v for r in result.runs) for v in ("PASS", "FAIL", "XFAIL", "XPASS", "REGRESSED", "ERROR")}
    counts["SKIPPED"] = sum(r.status == "skipped" for r in result.runs)
    if any(r.verdict == "NONDETERMINISTIC" for r in result.runs):
        counts["NONDETERMINISTIC"] = sum(r.verdict == "NONDETERMINISTIC" for r in result.runs)
    badges = "".join(f'<span class="{v}">{n} {v.lower()}</span>' for v, n in counts.items())
    rows, sections = [], []
    for r in result.runs:
        rid, a = run_id(r), assets.get(r.key, {})
        sc = by_name.get(r.scenario)
        rows.append(
            f'<tr class="run" id="row-{rid}"><td><a href="#{rid}">{_e(r.scenario)}</a></td><td class="num">{r.seed}</td>'
            f'<td class="{r.verdict}">{r.verdict}</td><td>{_criteria_cells(r, sc)}</td>'
            f'<td>{_baseline_cells(r, baseline)}</td><td class="num">{r.wall_time:.2f}</td>'
            f'<td>{"&#9654;" if "clip" in a else ""}</td></tr>')
        media = f'<img src="{a["image"]}" alt="trajectory, speed and clearance of {_e(r.key)}">' if "image" in a else ""
        if "clip" in a:
            w = a["clip_window"]
            media += (f'<video src="{a["clip"]}" controls muted preload="auto"></video><p class="muted">clip: '
                      f'{w["start"]:.1f}-{w["end"]:.1f} s around {_e(w["why"])} at {w["moment"]:.1f} s ({_e(w["how"])})</p>')
        if "clip_error" in a:
            media += f'<p class="bad">no clip: {_e(a["clip_error"])}</p>'
        reasons = "".join(f"<li>{_e(x)}</li>" for x in r.reasons())
        metrics = " &middot; ".join(f"{_e(k)} {_e(_fmt(v))}{(' ' + UNITS[k]) if UNITS.get(k) else ''}"
                                    for k, v in r.metrics.items() if k in UNITS)
        sections.append(f'<section class="run" id="{rid}"><h3>{_e(r.key)} <span class="{r.verdict}">{r.verdict}</span>'
                        f'</h3><ul>{reasons}</ul><p class="muted">{metrics} &middot; hash {r.trajectory_hash[:12]}</p>'
                        f'{media}</section>')
    notes = "".join(f"<li>{_e(n)}</li>" for n in result.notes)
    sweeps = _sweep_html(result, suite)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>drivesim regress: {_e(result.suite)} / {_e(result.driver)}</title>
<style>{CSS}</style></head><body>
<h1>drivesim regress: suite <code>{_e(result.suite)}</code>, driver <code>{_e(result.driver)}</code></h1>
<p class="counts">{badges}</p>
<table><tr><th>runs</th><td>{len(result.runs)}</td></tr>
<tr><th>result</th><td class="{'PASS' if result.passed else 'FAIL'}">{'PASSED' if result.passed else 'FAILED'}</td></tr>
<tr><th>wall time</th><td>{result.wall_time:.1f} s on {result.workers} worker(s); report built in {info['build_seconds']:.1f} s</td></tr>
<tr><th>driver</th><td>{_e(result.driver)}</td></tr>
<tr><th>git revision</th><td>{_e(info.get('git') or 'unknown')}</td></tr>
<tr><th>baseline</th><td>{_e(result.baseline or 'none')}</td></tr>
<tr><th>created</th><td>{_e(info['created'])}</td></tr></table>
{f'<ul>{notes}</ul>' if notes else ''}
{f'<h2>Sweeps</h2>{sweeps}' if sweeps else ''}
{_repeat_html(info.get('repeat'))}
<h2>Runs</h2>
<table id="runs"><tr><th>scenario</th><th>seed</th><th>result</th><th>criteria: value vs threshold</th>
<th>change vs baseline</th><th>wall s</th><th>clip</th></tr>
{''.join(rows)}
</table>
<p class="muted">Metric units and how each is computed: <code>scenarios/metrics.py</code>. Machine-readable: <a href="report.json">report.json</a>.</p>
{''.join(sections)}
</body></html>
"""


def write_report(out_dir: str | os.PathLike, result: SuiteResult, suite, driver, baseline: dict | None = None,
                 clips: str = "failing", workers: int = 1, env_overrides: dict | None = None,
                 repeat: dict | None = None) -> dict[str, Any]:
    """Build the report of ``result`` (run with ``record=True``) into ``out_dir``, replacing
    what is there only once the new report is complete. Returns ``path``, ``seconds``,
    ``bytes``, ``clips``, ``images``."""
    if clips not in CLIP_CHOICES:
        raise ReportError(f"clips must be one of {', '.join(CLIP_CHOICES)}, got {clips!r}")
    t0 = time.perf_counter()
    final = check_report_dir(out_dir)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.building-", dir=final.parent))
    os.chmod(tmp, 0o755)  # mkdtemp's 0700 would make the report private
    try:
        assets = build_assets(result, suite, tmp, driver, clips, workers, env_overrides)
        info = {"git": git_revision(), "created": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "repeat": repeat,
                "build_seconds": time.perf_counter() - t0}
        data = {**result.to_dict(), "report": {**info, "assets": assets, "clips": clips}}
        write_json_atomic(tmp / "report.json", data)
        (tmp / "index.html").write_text(render_html(result, suite, assets, baseline, info), encoding="utf-8")
        old = None
        if final.exists():
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            os.replace(final, old)
        try:
            os.replace(tmp, final)
        except OSError:
            if old is not None:
                os.replace(old, final)  # put the previous report back
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    size = sum(f.stat().st_size for f in final.rglob("*") if f.is_file())
    return {"path": str(final / "index.html"), "seconds": time.perf_counter() - t0, "bytes": size,
            "clips": sum("clip" in a for a in assets.values()), "images": sum("image" in a for a in assets.values())}
