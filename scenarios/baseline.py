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
import os
import tempfile
from pathlib import Path

from scenarios.spec import ScenarioError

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
            if r.status != "error"
        },
    }


def load_baseline(path: str | Path) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(path, None, "baseline file not found (create it with --update-baseline)") from None
    except (OSError, ValueError) as err:
        raise ScenarioError(path, None, f"not a readable baseline JSON file: {err}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ScenarioError(path, "format", f"expected {FORMAT!r}, got {data.get('format') if isinstance(data, dict) else data!r}")
    if not isinstance(data.get("runs"), dict):
        raise ScenarioError(path, "runs", "expected a table of runs")
    return data


def write_json_atomic(path: str | Path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_baseline(path: str | Path, result) -> dict:
    data = baseline_dict(result)
    write_json_atomic(path, data)
    return data
