"""Scenario and suite files: the TOML schema, loading and validation.

A scenario file (``scenarios/builtin/*.toml`` for the built-in ones)::

    name = "slalom"                      # optional, defaults to the file's stem
    description = "one line, shown by `drivesim scenarios`"
    seeds = [0, 1, 2]                    # reset seeds, one run each (default [0])
    xfail = ["random"]                   # drivers for which failing is expected (default [])
    tags = ["obstacles"]
    stop_after_laps = 1                  # end a run once this many laps are done (default: criteria.min_laps)
    max_steps = 3000                     # the runner's own cap on a run's steps

    [env]                                # everything but `id` is a keyword argument of the env: a field
                                         # of drivesim.EnvConfig, checked by it (the README's keyword table)
    id = "drivesim/Track-v0"             # a Gymnasium id (default drivesim/Track-v0)
    track = "oval"                       # built-in name, a .toml path (relative to this file) or "random:SEED"
    friction = 1.0                       # or [low, high]: a grip drawn at each reset
    sensor_noise = 0.0
    sensor_dropout = 0.0
    max_steps = 3000
    obstacles = [{s = 60.0, offset = 3.0, length = 1.0, width = 1.0}]
    start = {x = 0.0, y = 0.0, heading = 0.0}
    traffic = [{s = 120.0, speed = 8.0, behaviour = "calm"}]   # or an int: that many cars spread round

    [criteria]                           # every run must meet every criterion
    min_laps = 1                         # laps completed >= 1
    max_collisions = 0                   # collisions <= 0
    max_lap_time = 60.0                  # best completed lap <= 60 s
    min_clearance = 0.1                  # the smallest clearance seen >= 0.1 m
    min_progress = 100.0                 # metres along the centreline >= 100
    min_return = 0.0                     # episode return >= 0
    min_mean_speed = 2.0                 # mean speed >= 2 m/s
    min_steps = 10                       # the run lasted at least 10 steps
    min_progress_ratio = 0.8             # graded metrics (units, computation: scenarios/metrics.py)
    min_ttc = 1.0                        # smallest time to collision with an obstacle or car >= 1 s
    max_lateral_accel = 8.0              # peak sideways acceleration <= 8 m/s^2
    max_jerk = 80.0                      # peak jerk <= 80 m/s^3
    max_wall_margin_time = 2.0           # <= 2 s closer than 0.5 m to a wall or obstacle
    min_car_gap = 1.0                    # with traffic: the nearest car never came closer than 1 m

    [tolerances]                         # overrides the suite's, per metric
    lap_time = {abs = 0.2, rel = 0.02}

    [sweep]                              # optional: one scenario per combination (scenarios/sweep.py),
    friction = [0.5, 1.0]                # named "slalom[friction=0.5,sensor_noise=0.0]" and so on
    sensor_noise = [0.0, 0.05]

A highway-env scenario uses ``[env] id = "scenario/highway-v0"`` and ``config = {...}``
(highway-env's config, merged over the registry's; its keys are checked by
:func:`scenarios.highway.check_highway_settings`), ``lidar_cells`` and ``lidar_range``.

Why ``xfail`` and not a list of drivers expected to pass: a run that misses its criteria
fails for *every* driver unless that driver is listed in ``xfail``, so a worse policy (the
random driver, a bad checkpoint) always fails; a scenario that the reference driver is not
meant to pass says ``xfail = ["reference"]``.

A suite file (``scenarios/suites/*.toml``)::

    name = "builtin"
    description = "..."
    scenarios = ["lap-oval", "slalom", "extra/my.toml"]   # registry names or paths
    baseline = "../baselines/builtin.reference.json"     # optional, relative to this file
    check_hash = true                                     # compare trajectory hashes (default true)

    [tolerances]                         # per metric: a number (absolute) or {abs, rel}
    lap_time = {abs = 0.1, rel = 0.05}

Every error names the file, the field and the problem: :class:`ScenarioError`.

Why this module is long: its first 60 lines are the schema above, and the checks of both file
kinds (scenarios and suites: fields, seeds, criteria, tolerances) are one job; the env settings
are checked by their owners (``drivesim.check_env_kwargs``, ``scenarios.highway``).
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_ENV_ID = "drivesim/Track-v0"
NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]*$")

# metric name -> True if higher is better
METRICS: dict[str, bool] = {
    "laps": True,
    "lap_time": False,
    "collisions": False,
    "progress": True,
    "min_clearance": True,
    "return": True,
    "mean_speed": True,
    "steps": True,
    # graded metrics: units and computation in scenarios/metrics.py
    "progress_ratio": True,
    "min_ttc": True,
    "peak_lateral_accel": False,
    "peak_jerk": False,
    "wall_margin_time": False,
    "min_car_gap": True,
}

DEFAULT_TOLERANCES: dict[str, dict[str, float]] = {
    "laps": {"abs": 0.0, "rel": 0.0},
    "lap_time": {"abs": 0.25, "rel": 0.05},
    "collisions": {"abs": 0.0, "rel": 0.0},
    "progress": {"abs": 2.0, "rel": 0.05},
    "min_clearance": {"abs": 0.05, "rel": 0.1},
    "return": {"abs": 1.0, "rel": 0.05},
    "mean_speed": {"abs": 0.2, "rel": 0.05},
    "steps": {"abs": 0.0, "rel": 0.5},
    "progress_ratio": {"abs": 0.02, "rel": 0.03},
    "min_ttc": {"abs": 0.1, "rel": 0.1},
    "peak_lateral_accel": {"abs": 0.3, "rel": 0.1},
    "peak_jerk": {"abs": 2.0, "rel": 0.2},
    "wall_margin_time": {"abs": 0.25, "rel": 0.1},
    "min_car_gap": {"abs": 0.1, "rel": 0.1},
}

# criterion -> (metric, comparison, kind)
CRITERIA: dict[str, tuple[str, str, str]] = {
    "min_laps": ("laps", ">=", "int"),
    "max_collisions": ("collisions", "<=", "int"),
    "max_lap_time": ("lap_time", "<=", "positive"),
    "min_clearance": ("min_clearance", ">=", "number"),
    "min_progress": ("progress", ">=", "number"),
    "min_return": ("return", ">=", "number"),
    "min_mean_speed": ("mean_speed", ">=", "number"),
    "min_steps": ("steps", ">=", "int"),
    "min_progress_ratio": ("progress_ratio", ">=", "number"),
    "min_ttc": ("min_ttc", ">=", "nonneg"),
    "max_lateral_accel": ("peak_lateral_accel", "<=", "positive"),
    "max_jerk": ("peak_jerk", "<=", "positive"),
    "max_wall_margin_time": ("wall_margin_time", "<=", "nonneg"),
    "min_car_gap": ("min_car_gap", ">=", "number"),
}

SCENARIO_FIELDS = {"name", "description", "seeds", "xfail", "tags", "stop_after_laps", "max_steps", "sweep",
                   "env", "criteria", "tolerances"}
SUITE_FIELDS = {"name", "description", "scenarios", "baseline", "check_hash", "tolerances", "seeds"}

class ScenarioError(ValueError):
    """A scenario or suite file (or name) is invalid. The message names the file, the field
    and the problem."""

    def __init__(self, source: str | Path, field_name: str | None, problem: str):
        self.source = str(source)
        self.field = field_name
        self.problem = problem
        where = f"{self.source}: field '{field_name}'" if field_name else self.source
        super().__init__(f"{where}: {problem}")


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    env_id: str
    env_kwargs: dict[str, Any]
    seeds: tuple[int, ...] = (0,)
    criteria: dict[str, float] = field(default_factory=dict)
    xfail: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()
    stop_after_laps: int | None = None
    max_steps: int | None = None
    tolerances: dict[str, dict[str, float]] = field(default_factory=dict)
    source: str = ""
    # a [sweep] table: per combination (params, env_kwargs); suites run scenarios.sweep.expand(sc)
    sweep: tuple = ()
    params: tuple = ()  # an expanded run's swept values, ((param, value), ...)

    @property
    def family(self) -> str:
        return "highway-env" if self.env_id.split(":")[-1].startswith("scenario/") else "drivesim"

    def gym_id(self) -> str:
        """The id with its module prefix, so that ``gymnasium.make`` works in a fresh process."""
        if ":" in self.env_id:
            return self.env_id
        if self.env_id.startswith("drivesim/"):
            return "drivesim:" + self.env_id
        if self.env_id.startswith("scenario/"):
            return "scenarios:" + self.env_id
        return self.env_id

    def expected_to_fail(self, driver_name: str) -> bool:
        return driver_name in self.xfail or "*" in self.xfail


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    scenarios: tuple[Scenario, ...]
    baseline: str | None = None
    check_hash: bool = True
    tolerances: dict[str, dict[str, float]] = field(default_factory=dict)
    source: str = ""

    def tolerance(self, scenario: Scenario, metric: str) -> dict[str, float]:
        tol = dict(DEFAULT_TOLERANCES.get(metric, {"abs": 0.0, "rel": 0.0}))
        tol.update(self.tolerances.get(metric, {}))
        tol.update(scenario.tolerances.get(metric, {}))
        return tol


# -- validation helpers ---------------------------------------------------------------

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _unknown(src, where: str, key: str, known) -> ScenarioError:
    close = difflib.get_close_matches(key, sorted(known), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return ScenarioError(src, f"{where}{key}", f"unknown field{hint}; known fields: {', '.join(sorted(known))}")


def _check_kind(src, fname: str, value: Any, kind: str) -> Any:
    def bad(expected: str):
        return ScenarioError(src, fname, f"expected {expected}, got {value!r}")

    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise bad("a non-negative integer")
    elif kind == "posint":
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise bad("a positive integer")
    elif kind == "number":
        if not _is_number(value):
            raise bad("a number")
        value = float(value)
    elif kind == "positive":
        if not _is_number(value) or value <= 0:
            raise bad("a positive number")
        value = float(value)
    elif kind == "nonneg":
        if not _is_number(value) or value < 0:
            raise bad("a non-negative number")
        value = float(value)
    elif kind == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
    return value


def _tolerances(src, where: str, raw: Any) -> dict[str, dict[str, float]]:
    if not isinstance(raw, dict):
        raise ScenarioError(src, where.rstrip("."), f"expected a table of metric tolerances, got {raw!r}")
    out: dict[str, dict[str, float]] = {}
    for metric, tol in raw.items():
        if metric not in METRICS:
            raise _unknown(src, where, metric, METRICS)
        fname = f"{where}{metric}"
        if _is_number(tol):
            tol = {"abs": tol}
        if not isinstance(tol, dict):
            raise ScenarioError(src, fname, f"expected a number or a table {{abs = ..., rel = ...}}, got {tol!r}")
        entry = {}
        for k, v in tol.items():
            if k not in ("abs", "rel"):
                raise _unknown(src, f"{fname}.", k, ("abs", "rel"))
            entry[k] = _check_kind(src, f"{fname}.{k}", v, "nonneg")
        out[metric] = entry
    return out


def _read_toml(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(path, None, f"cannot read: {err}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(path, None, f"invalid TOML: {err}") from None


def _check_drivesim_settings(src: Path, env_id: str, kwargs: dict) -> None:
    """Validate the ``[env]`` table with drivesim's own checks (:func:`drivesim.check_env_kwargs`:
    the settings, the track, the obstacles and the start), reported as ``env.<key>`` of this file."""
    from drivesim import check_env_kwargs
    from drivesim.config import EnvConfig, EnvConfigError, UnknownSettingError

    try:
        check_env_kwargs(env_id, kwargs)
    except UnknownSettingError as err:
        if err.key == "track":  # RandomTrack-v0: no track
            raise ScenarioError(src, "env.track", f"{env_id} does not take a track: {err.problem}") from None
        raise _unknown(src, "env.", err.key, EnvConfig.names()) from None
    except EnvConfigError as err:
        raise ScenarioError(src, f"env.{err.key}", err.problem) from None
    except ValueError as err:  # not a drivesim env id
        raise ScenarioError(src, "env.id", str(err)) from None


def _resolve_track(src: Path, value: str) -> str:
    """A track path is relative to the scenario file; names and ``random:SEED`` are kept."""
    if value.startswith("random:"):
        return value
    if value.endswith(".toml") or "/" in value or "\\" in value:
        p = Path(value)
        if not p.is_absolute():
            p = (src.parent / p).resolve()
        if not p.exists():
            raise ScenarioError(src, "env.track", f"track file {value!r} not found (looked at {p})")
        return str(p)
    return value


def parse_scenario(data: dict, source: str | Path) -> Scenario:
    src = Path(source)
    if not isinstance(data, dict):
        raise ScenarioError(src, None, "expected a TOML table")
    for key in data:
        if key not in SCENARIO_FIELDS:
            raise _unknown(src, "", key, SCENARIO_FIELDS)

    sweep = ()
    if "sweep" in data:  # every value checked as [env] checks it (scenarios/sweep.py)
        from scenarios.sweep import parse_sweep

        sweep = parse_sweep(src, data, parse_scenario, ScenarioError)
    name = data.get("name", src.stem)
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise ScenarioError(src, "name", f"expected a lower-case name of letters, digits, '-', '_' or '.', got {name!r}")
    description = data.get("description")
    if not isinstance(description, str) or not description.strip():
        raise ScenarioError(src, "description", "missing: every scenario needs a one-line description")
    if "\n" in description.strip():
        raise ScenarioError(src, "description", "must be one line")

    seeds = data.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise ScenarioError(src, "seeds", f"expected a non-empty list of non-negative integers, got {seeds!r}")
    for i, s in enumerate(seeds):
        _check_kind(src, f"seeds[{i}]", s, "int")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError(src, "seeds", f"repeated seeds in {seeds!r}")

    def str_list(key: str) -> tuple[str, ...]:
        v = data.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ScenarioError(src, key, f"expected a list of strings, got {v!r}")
        return tuple(v)

    xfail = str_list("xfail")
    tags = str_list("tags")
    stop_after_laps = data.get("stop_after_laps")
    if stop_after_laps is not None:
        _check_kind(src, "stop_after_laps", stop_after_laps, "posint")
    max_steps = data.get("max_steps")
    if max_steps is not None:
        _check_kind(src, "max_steps", max_steps, "posint")

    env = data.get("env")
    if env is None:
        raise ScenarioError(src, "env", "missing: the [env] table (at least `track = ...` for drivesim)")
    if not isinstance(env, dict):
        raise ScenarioError(src, "env", f"expected a table, got {env!r}")
    env = dict(env)
    env_id = env.pop("id", DEFAULT_ENV_ID)
    if not isinstance(env_id, str) or not env_id:
        raise ScenarioError(src, "env.id", f"expected a Gymnasium id, got {env_id!r}")
    bare_id = env_id.split(":")[-1]
    kwargs: dict[str, Any] = {}
    if bare_id.startswith("drivesim/"):
        kwargs = dict(env)
        if isinstance(kwargs.get("track"), str):
            kwargs["track"] = _resolve_track(src, kwargs["track"])
        if bare_id == DEFAULT_ENV_ID and "track" not in kwargs:
            raise ScenarioError(src, "env.track", "missing: which track to drive (a name, a .toml path or 'random:SEED')")
        _check_drivesim_settings(src, env_id, kwargs)
    elif bare_id.startswith("scenario/"):
        from scenarios.highway import HighwaySettingError, check_highway_settings

        try:
            kwargs = check_highway_settings(bare_id[len("scenario/"):].rsplit("-v", 1)[0], env)
        except HighwaySettingError as err:
            if err.key == "id":
                raise ScenarioError(src, "env.id", f"{env_id!r}: {err.problem}") from None
            raise ScenarioError(src, f"env.{err.key}", err.problem) from None
    else:
        kwargs = env  # someone else's env: passed through unchecked

    criteria_raw = data.get("criteria", {})
    if not isinstance(criteria_raw, dict):
        raise ScenarioError(src, "criteria", f"expected a table, got {criteria_raw!r}")
    criteria: dict[str, float] = {}
    for key, value in criteria_raw.items():
        if key not in CRITERIA:
            raise _unknown(src, "criteria.", key, CRITERIA)
        criteria[key] = _check_kind(src, f"criteria.{key}", value, CRITERIA[key][2])
    if stop_after_laps is None and criteria.get("min_laps"):
        stop_after_laps = int(criteria["min_laps"])

    tolerances = _tolerances(src, "tolerances.", data.get("tolerances", {}))
    return Scenario(
        name=name, description=description.strip(), env_id=env_id, env_kwargs=kwargs, seeds=tuple(seeds),
        criteria=criteria, xfail=xfail, tags=tags, stop_after_laps=stop_after_laps, max_steps=max_steps,
        tolerances=tolerances, source=str(src), sweep=sweep,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate one scenario file."""
    path = Path(path)
    return parse_scenario(_read_toml(path), path)


def parse_suite(data: dict, source: str | Path, resolve) -> Suite:
    """``resolve(entry, suite_path, field) -> Scenario`` turns a registry name or a path into a scenario."""
    src = Path(source)
    for key in data:
        if key not in SUITE_FIELDS:
            raise _unknown(src, "", key, SUITE_FIELDS)
    name = data.get("name", src.stem)
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise ScenarioError(src, "name", f"expected a lower-case name, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(src, "description", f"expected a string, got {description!r}")
    entries = data.get("scenarios")
    if not isinstance(entries, list) or not entries or not all(isinstance(e, str) for e in entries):
        raise ScenarioError(src, "scenarios", f"expected a non-empty list of scenario names or paths, got {entries!r}")
    from scenarios.sweep import expand

    scenarios = []
    seen = set()
    for i, entry in enumerate(entries):
        for sc in expand(resolve(entry, src, f"scenarios[{i}]")):
            if sc.name in seen:
                raise ScenarioError(src, f"scenarios[{i}]", f"scenario {sc.name!r} is listed twice")
            seen.add(sc.name)
            scenarios.append(sc)
    seeds = data.get("seeds")
    if seeds is not None:  # the suite overrides every scenario's seeds
        if not isinstance(seeds, list) or not seeds:
            raise ScenarioError(src, "seeds", f"expected a non-empty list of non-negative integers, got {seeds!r}")
        for i, s in enumerate(seeds):
            _check_kind(src, f"seeds[{i}]", s, "int")
        from dataclasses import replace

        scenarios = [replace(sc, seeds=tuple(seeds)) for sc in scenarios]
    baseline = data.get("baseline")
    if baseline is not None:
        if not isinstance(baseline, str):
            raise ScenarioError(src, "baseline", f"expected a path, got {baseline!r}")
        p = Path(baseline)
        baseline = str(p if p.is_absolute() else (src.parent / p).resolve())
    check_hash = data.get("check_hash", True)
    _check_kind(src, "check_hash", check_hash, "bool")
    tolerances = _tolerances(src, "tolerances.", data.get("tolerances", {}))
    return Suite(name=name, description=description, scenarios=tuple(scenarios), baseline=baseline,
                 check_hash=check_hash, tolerances=tolerances, source=str(src))
