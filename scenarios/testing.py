"""Put a scenario suite inside your own pytest run with one line::

    # tests/test_my_driver.py
    import scenarios
    test_builtin_suite = scenarios.pytest_suite("builtin", driver="reference")

Each scenario of the suite becomes one test, ``test_builtin_suite[slalom]``, that runs the
scenario on all its seeds (in the test's process) and fails with the criteria it missed (or
the metrics that regressed against ``baseline``, and a changed trajectory hash). A scenario
that the driver is expected to fail (its ``xfail``) is reported as xfail. ``driver`` is a
driver name or a factory ``env -> policy`` (e.g. ``lambda env: my_policy``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def pytest_suite(suite: str | Path = "builtin", driver: Any = "reference", baseline: str | Path | None = None,
                 scenarios: list[str] | None = None):
    """A pytest test function parametrised over the suite's scenarios (assign it to a
    ``test_*`` name in a test module). ``baseline``: a baseline file to compare with
    (default: none). ``scenarios``: only these names."""
    import pytest

    from scenarios.baseline import load_baseline
    from scenarios.drivers import driver_name
    from scenarios.registry import load_suite
    from scenarios.runner import compare_run, run_scenario

    loaded = load_suite(suite)
    chosen = [sc for sc in loaded.scenarios if scenarios is None or sc.name in scenarios]
    base = load_baseline(baseline) if baseline is not None else None
    name = driver_name(driver)

    @pytest.mark.parametrize("scenario", chosen, ids=[sc.name for sc in chosen])
    def test_scenario(scenario):
        runs = [run_scenario(scenario, seed, driver) for seed in scenario.seeds]
        if base is not None:
            for r in runs:
                compare_run(r, base.get("runs", {}).get(r.key), loaded, scenario)
        errors = [r for r in runs if r.status == "error"]
        if errors:
            pytest.fail(f"{errors[0].key}: error\n{errors[0].error}", pytrace=False)
        regressed = [r for r in runs if r.regressions]
        missed = [r for r in runs if r.status == "fail"]
        lines = [f"{r.key}: " + "; ".join(r.criteria_failures) for r in missed]
        lines += [f"{r.key} regressed: " + "; ".join(r.regressions) for r in regressed]
        if lines:
            pytest.fail(f"scenario {scenario.name!r} with driver {name!r}:\n  " + "\n  ".join(lines), pytrace=False)
        if any(r.status == "xfail" for r in runs):
            pytest.xfail(f"{scenario.name}: expected to fail for driver {name!r}: "
                         + "; ".join(f for r in runs for f in r.criteria_failures))

    test_scenario.__doc__ = f"scenario suite {loaded.name!r} with driver {name!r}"
    return test_scenario
