"""``--repeat K``: run every (scenario, seed) K times, to catch nondeterminism and flaky scenarios.

- *Nondeterminism*: a seeded simulator must give the same trajectory hash on every repeat
  (in whichever worker process it ran). A run whose K hashes disagree gets the verdict
  ``NONDETERMINISTIC``, fails, and is named in the summary.
- *Pass rate*: per scenario, the share of its runs (every seed, every repeat) that met their
  criteria. A scenario whose pass rate lies strictly between 0 and 1 is *flaky*: with sensor
  noise or randomisation drawn from the seed, it passes on some seeds and fails on others.

The result keeps the first repeat's runs (their metrics, baseline comparison and, with
``record=True``, trajectories), each with ``repeat = {"hashes": [...], "statuses": [...]}``,
and ``SuiteResult.repeat`` holds the summary.
"""

from __future__ import annotations

import time
from typing import Any

from scenarios.runner import SuiteResult, run_suite


def repeat_summary(k: int, runs_by_key: dict[str, list]) -> dict[str, Any]:
    """Pass rates, flaky scenarios and nondeterministic runs of ``k`` repeats (``runs_by_key``:
    run key -> its K results)."""
    scenarios: dict[str, dict] = {}
    nondeterministic = []
    for key, runs in runs_by_key.items():
        first = runs[0]
        if len({r.trajectory_hash for r in runs if r.status != "error"}) > 1:
            nondeterministic.append(key)
        s = scenarios.setdefault(first.scenario, {"runs": 0, "passed": 0})
        s["runs"] += len(runs)
        s["passed"] += sum(r.status in ("pass", "xpass") for r in runs)
    for s in scenarios.values():
        s["pass_rate"] = s["passed"] / s["runs"] if s["runs"] else 0.0
        s["flaky"] = 0.0 < s["pass_rate"] < 1.0
    return {"k": k, "nondeterministic": nondeterministic, "scenarios": scenarios,
            "flaky": [n for n, s in scenarios.items() if s["flaky"]]}


def run_repeated(suite, driver: Any = "reference", repeat: int = 2, baseline: dict | None = None,
                 record: bool = False, progress=None, **kwargs) -> SuiteResult:
    """:func:`scenarios.runner.run_suite` ``repeat`` times; see the module docstring."""
    if not isinstance(repeat, int) or isinstance(repeat, bool) or repeat < 1:
        raise ValueError(f"repeat must be a positive integer, got {repeat!r}")
    t0 = time.perf_counter()
    first = run_suite(suite, driver=driver, baseline=baseline, record=record, progress=progress, **kwargs)
    runs_by_key = {r.key: [r] for r in first.runs}
    for _ in range(repeat - 1):
        again = run_suite(suite, driver=driver, progress=progress, **kwargs)
        for r in again.runs:
            runs_by_key[r.key].append(r)
    summary = repeat_summary(repeat, runs_by_key)
    for r in first.runs:
        r.repeat = {"hashes": [x.trajectory_hash for x in runs_by_key[r.key]],
                    "statuses": [x.status for x in runs_by_key[r.key]],
                    "nondeterministic": r.key in summary["nondeterministic"]}
    first.repeat = summary
    for key in summary["nondeterministic"]:
        first.notes.append(f"nondeterministic: {key} gave {len(set(runs_by_key[key][0].repeat['hashes']))} "
                           f"different trajectory hashes in {repeat} repeats")
    if summary["flaky"]:
        first.notes.append("flaky (pass rate strictly between 0 and 1): " + ", ".join(
            f"{n} {summary['scenarios'][n]['pass_rate']:.0%}" for n in summary["flaky"]))
    first.wall_time = time.perf_counter() - t0
    return first
