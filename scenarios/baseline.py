"""Baselines: the metrics and trajectory hash of every run of a suite, as JSON.

Format::

    {"format": "drivesim-scenarios-baseline/1", "suite": "builtin", "driver": "reference",
     "created": "2026-...Z",
     "runs": {"slalom/seed=0": {"status": "pass", "trajectory_hash": "ab12...",
                                "metrics": {"laps": 1, "lap_time": 31.2, ...}}}}

:func:`write_baseline` writes atomically (a temporary file in the same folder, fsync,
``os.replace``), so that an interrupted update never leaves a half-written baseline.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path

from drivesim.atomic import atomic_write

from scenarios.spec import METRICS, ScenarioError

FORMAT = "drivesim-scenarios-baseline/1"


def baseline_dict(result) -> dict:
    return {
        "format": FORMAT,
        "suite": result.suite,
        "driver": result.driver,
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "runs": {
            r.key: {"status": r.status, "trajectory_hash": r.trajectory_hash,
                    "metrics": {k: v for k, v in r.metrics.items() if k != "stop_reason"}}
            for r in result.runs
            if r.status not in ("error", "n/a")
        },
    }


STATUSES = ("pass", "fail", "xfail", "xpass")


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a number a baseline may hold")


def load_baseline(path: str | Path) -> dict:
    """Read and validate a baseline, so that a bad one is refused before a suite runs: every
    run entry is a table with a known status, a hash string and finite numeric metrics (NaN
    or Infinity would silently turn the comparison off)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except FileNotFoundError:
        raise ScenarioError(path, None, "baseline file not found (create it with --update-baseline)") from None
    except (OSError, ValueError) as err:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ScenarioError(path, None, f"not a readable baseline JSON file: {err}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ScenarioError(path, "format", f"expected {FORMAT!r}, got {data.get('format') if isinstance(data, dict) else data!r}")
    for key in ("suite", "driver"):
        if not isinstance(data.get(key), str):
            raise ScenarioError(path, key, f"expected a string, got {data.get(key)!r}")
    if not isinstance(data.get("runs"), dict):
        raise ScenarioError(path, "runs", "expected a table of runs")
    for key, entry in data["runs"].items():
        _check_entry(path, f"runs.{key}", entry)
    return data


def _check_entry(path: Path, where: str, entry) -> None:
    if not isinstance(entry, dict):
        raise ScenarioError(path, where, f"expected a table with status, trajectory_hash and metrics, got {entry!r}")
    if entry.get("status") not in STATUSES:
        raise ScenarioError(path, f"{where}.status", f"expected one of {', '.join(STATUSES)}, got {entry.get('status')!r}")
    if not isinstance(entry.get("trajectory_hash", ""), str):
        raise ScenarioError(path, f"{where}.trajectory_hash", f"expected a string, got {entry.get('trajectory_hash')!r}")
    metrics = entry.get("metrics", {})
    if not isinstance(metrics, dict):
        raise ScenarioError(path, f"{where}.metrics", f"expected a table of metrics, got {metrics!r}")
    for name, value in metrics.items():
        values = value if isinstance(value, list) and name not in METRICS else [value]
        for v in values:
            ok = v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
            if not ok and not (name not in METRICS and isinstance(v, str)):
                raise ScenarioError(path, f"{where}.metrics.{name}", f"expected a finite number or null, got {value!r}")


def write_json_atomic(path: str | Path, data, allow_nan: bool = True) -> None:
    with atomic_write(path) as f:
        json.dump(data, f, indent=1, sort_keys=True, allow_nan=allow_nan)
        f.write("\n")


def write_baseline(path: str | Path, result) -> dict:
    data = baseline_dict(result)
    write_json_atomic(path, data, allow_nan=False)
    return data


def update_problems(result, old: dict | None) -> list[str]:
    """Why writing ``result`` over the baseline ``old`` would lose something: a run that
    failed or errored (a failing run is no reference, an errored one would delete its
    entry), another driver than the baseline's, or entries this run did not measure."""
    problems = [f"{r.key} {'errored' if r.status == 'error' else 'failed its criteria'}"
                for r in result.runs if r.status in ("fail", "error")]
    if old is not None:
        if old.get("driver") != result.driver:
            problems.append(f"the baseline was recorded with driver {old.get('driver')!r}, this run used {result.driver!r}")
        recorded = {r.key for r in result.runs if r.status not in ("error", "n/a")}
        named = {r.key for r in result.runs if r.status in ("fail", "error")}  # already listed
        dropped = sorted(set(old.get("runs", {})) - recorded - named)
        if dropped:
            problems.append(f"{len(dropped)} baseline entries were not measured and would be deleted: {', '.join(dropped[:5])}"
                            + (" ..." if len(dropped) > 5 else ""))
    return problems


def describe_replacement(old: dict | None, new: dict) -> list[str]:
    """What writing ``new`` over ``old`` changes, one line per changed entry."""
    if old is None:
        return [f"a new baseline: {len(new['runs'])} runs, driver {new['driver']!r}"]
    lines = [f"replaces the baseline of {old.get('created', '?')} (driver {old.get('driver')!r}, {len(old['runs'])} runs) "
             f"with {len(new['runs'])} runs of driver {new['driver']!r}"]
    for key in sorted(set(old["runs"]) | set(new["runs"])):
        before, after = old["runs"].get(key), new["runs"].get(key)
        if after is None:
            lines.append(f"  {key}: deleted (was {before.get('status')})")
        elif before is None:
            lines.append(f"  {key}: added ({after['status']})")
        elif before != after:
            if before.get("status") != after["status"]:
                lines.append(f"  {key}: status {before.get('status')} -> {after['status']}")
            else:
                lines.append(f"  {key}: metrics or trajectory hash changed")
    return lines
