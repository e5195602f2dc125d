"""The one registry: drivesim situations and highway-env scenarios, every one a TOML file in
``scenarios/builtin/``, under one naming scheme:

- ``scenarios.make(NAME)`` builds the env (``gymnasium.make(id, **kwargs)``);
- ``scenarios.resolve_env(NAME) -> (gym_id, env_kwargs)`` gives what an agent trains on
  (``drivesim train --env scenario:NAME``), in the ``module:namespace/Name-v0`` form, so
  that ``gymnasium.make(gym_id, **env_kwargs)`` works in a fresh process;
- every built-in scenario is also a Gymnasium id ``scenario/NAME-v0``
  (``gymnasium.make("scenarios:scenario/NAME-v0")``).
"""

from __future__ import annotations

import copy
import difflib
import functools
from pathlib import Path
from typing import Any

from scenarios.spec import Scenario, ScenarioError, Suite, load_scenario, parse_suite, _read_toml
from scenarios.sweep import expand

PACKAGE_DIR = Path(__file__).resolve().parent
BUILTIN_DIR = PACKAGE_DIR / "builtin"
SUITES_DIR = PACKAGE_DIR / "suites"
BASELINES_DIR = PACKAGE_DIR / "baselines"
REGISTRY = "scenario registry"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


@functools.lru_cache(maxsize=None)
def _load_builtin(name: str) -> Scenario:
    sc = load_scenario(BUILTIN_DIR / f"{name}.toml")
    if sc.name != name:
        raise ScenarioError(sc.source, "name", f"a built-in scenario's name must be its file's stem {name!r}, got {sc.name!r}")
    return sc


def list_scenarios(family: str | None = None) -> list[Scenario]:
    """Every built-in scenario (optionally one family: ``"drivesim"`` or ``"highway-env"``)."""
    out = [_load_builtin(n) for n in builtin_names()]
    return [s for s in out if family is None or s.family == family]


def normalise_name(name: str) -> str:
    """``scenario:NAME``, ``scenario/NAME-v0`` and ``scenarios:scenario/NAME-v0`` all mean ``NAME``."""
    for prefix in ("scenarios:", "scenario:"):
        if name.startswith(prefix):
            name = name[len(prefix):]
    if name.startswith("scenario/") and name.endswith("-v0"):
        name = name[len("scenario/"):-len("-v0")]
    return name


def _looks_like_path(entry: str) -> bool:
    entry = normalise_name(entry)
    return entry.endswith(".toml") or "/" in entry or "\\" in entry


def get_scenario(name_or_path: str, base: Path | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario file by path (relative to ``base``'s folder)."""
    if isinstance(name_or_path, Path) or _looks_like_path(str(name_or_path)):
        p = Path(name_or_path)
        if not p.is_absolute() and base is not None:
            p = base.parent / p
        return load_scenario(p)
    name = normalise_name(str(name_or_path))
    names = builtin_names()
    if name not in names:
        close = difflib.get_close_matches(name, names, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ScenarioError(REGISTRY, None, f"unknown scenario {name!r}{hint} (`drivesim scenarios` lists them all)")
    return _load_builtin(name)


def resolve_env(name_or_path: str) -> tuple[str, dict[str, Any]]:
    """``(gym_id, env_kwargs)`` of a scenario, for ``gymnasium.make(gym_id, **env_kwargs)``."""
    sc = get_scenario(name_or_path)
    return sc.gym_id(), copy.deepcopy(sc.env_kwargs)


def make(name_or_path: str | Scenario, **overrides: Any):
    """Build a scenario's env; ``overrides`` update its keyword arguments (e.g. ``render_mode``)."""
    import gymnasium

    sc = name_or_path if isinstance(name_or_path, Scenario) else get_scenario(name_or_path)
    return gymnasium.make(sc.gym_id(), **{**copy.deepcopy(sc.env_kwargs), **overrides})


# -- suites ---------------------------------------------------------------------------

def builtin_suite_names() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def _resolve_entry(entry: str, suite_path: Path, field_name: str) -> Scenario:
    if _looks_like_path(entry):
        p = Path(entry)
        if not p.is_absolute():
            p = suite_path.parent / p
        if not p.exists():
            raise ScenarioError(suite_path, field_name, f"scenario file {entry!r} not found (looked at {p})")
        return load_scenario(p)
    try:
        return get_scenario(entry)
    except ScenarioError as err:
        if err.source == REGISTRY:
            raise ScenarioError(suite_path, field_name, err.problem) from None
        raise


def load_suite(name_or_path: str | Path) -> Suite:
    """A suite by built-in name or path; a single scenario's name (or file) is a suite of one."""
    entry = str(name_or_path)
    if not _looks_like_path(entry):
        entry = normalise_name(entry)
    if _looks_like_path(entry):
        p = Path(entry)
        if not p.exists():
            raise ScenarioError(p, None, "no such file")
        data = _read_toml(p)
        if "scenarios" not in data and "env" in data:  # a scenario file (a swept one: all its runs)
            sc = load_scenario(p)
            return Suite(name=sc.name, description=sc.description, scenarios=tuple(expand(sc)), source=str(p))
        return parse_suite(data, p, _resolve_entry)
    if entry in builtin_suite_names():
        p = SUITES_DIR / f"{entry}.toml"
        return parse_suite(_read_toml(p), p, _resolve_entry)
    if entry in builtin_names():
        sc = get_scenario(entry)
        return Suite(name=sc.name, description=sc.description, scenarios=tuple(expand(sc)), source=sc.source)
    known = builtin_suite_names()
    close = difflib.get_close_matches(entry, known + builtin_names(), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ScenarioError(REGISTRY, None, f"unknown suite {entry!r}{hint} (built-in suites: {', '.join(known) or 'none'};"
                        " a scenario name or a .toml path also works)")


# -- Gymnasium ids ----------------------------------------------------------------------

def _make_scenario_env(scenario: str, **overrides: Any):
    """Entry point of ``scenario/NAME-v0`` for a drivesim scenario: the drivesim env itself,
    built with the scenario's keyword arguments (``gymnasium.make`` adds its usual wrappers)."""
    import importlib

    import gymnasium
    from gymnasium.envs.registration import load_env_creator

    sc = get_scenario(scenario)
    gid = sc.gym_id()
    if ":" in gid:
        module, gid = gid.split(":", 1)
        importlib.import_module(module)
    spec = gymnasium.spec(gid)
    creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    return creator(**{**(spec.kwargs or {}), **copy.deepcopy(sc.env_kwargs), **overrides})


def register_envs() -> None:
    from gymnasium.envs.registration import register, registry

    from scenarios.highway import register_highway_envs

    register_highway_envs()
    for name in builtin_names():
        gid = f"scenario/{name}-v0"
        if gid not in registry:
            register(id=gid, entry_point="scenarios.registry:_make_scenario_env", kwargs={"scenario": name})
