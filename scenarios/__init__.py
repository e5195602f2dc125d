"""scenarios: one registry of drivesim situations and highway-env scenarios, scenario files
with success criteria, and a regression runner.

    import scenarios
    env = scenarios.make("slalom")                    # any registry name
    gym_id, kwargs = scenarios.resolve_env("slalom")   # what an agent trains on
    suite = scenarios.load_suite("builtin")
    result = scenarios.run_suite(suite, driver="reference", workers=2)

A policy is any callable ``obs -> action``; a driver factory is a callable ``env -> policy``.
This package never imports ``agents`` or ``drivesim_cli``.
"""

from __future__ import annotations

from scenarios.drivers import BUILTIN_DRIVERS, Driver
from scenarios.registry import (
    get_scenario,
    list_scenarios,
    load_suite,
    make,
    register_envs,
    resolve_env,
)
from scenarios.spec import Scenario, ScenarioError, Suite, load_scenario

register_envs()

__all__ = [
    "BUILTIN_DRIVERS",
    "Driver",
    "Scenario",
    "ScenarioError",
    "Suite",
    "get_scenario",
    "list_scenarios",
    "load_scenario",
    "load_suite",
    "make",
    "resolve_env",
    "run_suite",
    "pytest_suite",
    "load_baseline",
    "write_baseline",
]


def run_suite(*args, **kwargs):
    """See :func:`scenarios.runner.run_suite`."""
    from scenarios.runner import run_suite as _run_suite

    return _run_suite(*args, **kwargs)


def pytest_suite(*args, **kwargs):
    """See :func:`scenarios.testing.pytest_suite`."""
    from scenarios.testing import pytest_suite as _pytest_suite

    return _pytest_suite(*args, **kwargs)


def load_baseline(path):
    from scenarios.baseline import load_baseline as _load

    return _load(path)


def write_baseline(path, result):
    from scenarios.baseline import write_baseline as _write

    return _write(path, result)
