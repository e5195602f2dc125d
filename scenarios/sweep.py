"""Parameter sweeps: a scenario's ``[sweep]`` table of value lists expands into one scenario
per combination, named ``name[friction=0.3,traffic=4]``::

    description = "grip and traffic on the oval"
    [env]
    track = "oval"
    [sweep]                      # every key is an [env] setting; every value a non-empty list
    friction = [0.3, 0.5, 0.7]
    sensor_noise = [0.0, 0.1]    # 3 x 2 = 6 scenarios, each run on every seed

Every value is checked as the ``[env]`` table checks that setting (drivesim's ``EnvConfig``,
highway-env's settings), so an unknown parameter, an empty list or a value of the wrong type
is refused naming ``sweep.<param>``. The combinations expand in the order written (the last
parameter varies fastest). The HTML report draws a pass/fail grid over the first two
parameters (:func:`scenarios.html_report.sweep_grids`).

``scenarios.make(NAME)`` on a swept scenario builds its ``[env]`` as written; suites (and
``drivesim regress --suite FILE``) run the expanded scenarios.
"""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import replace
from typing import Any, Callable

MAX_COMBINATIONS = 1000


def format_value(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value, separators=(",", ":"))


def run_name(base: str, params: dict[str, Any]) -> str:
    return f"{base}[{','.join(f'{k}={format_value(v)}' for k, v in params.items())}]"


def parse_sweep(src, data: dict, parse: Callable[[dict, Any], Any], error) -> tuple[tuple[dict, dict], ...]:
    """Validate ``data["sweep"]`` and return, per combination, ``(params, env_kwargs)`` (the
    env keyword arguments as ``parse`` normalises them). ``parse(data, src)`` parses a
    scenario table without a sweep; ``error(src, field, problem)`` makes the error."""
    raw = data["sweep"]
    if not isinstance(raw, dict) or not raw:
        raise error(src, "sweep", f"expected a table of parameter = [values, ...], got {raw!r}")
    env = data.get("env") if isinstance(data.get("env"), dict) else {}
    base = {k: v for k, v in data.items() if k != "sweep"}
    for param, values in raw.items():
        where = f"sweep.{param}"
        if param == "id":
            raise error(src, where, "the env id cannot be swept (one scenario per env)")
        if not isinstance(values, list):
            raise error(src, where, f"expected a list of values, got {values!r}")
        if not values:
            raise error(src, where, "empty list: give at least one value")
        for i, value in enumerate(values):
            try:
                parse({**base, "env": {**env, param: value}}, src)
            except ValueError as err:
                problem = getattr(err, "problem", str(err))
                if getattr(err, "field", None) == f"env.{param}":
                    if "unknown field" in problem:
                        raise error(src, where, "unknown parameter: not a setting of this env; "
                                    + problem.replace("unknown field", "").lstrip("; ")) from None
                    raise error(src, f"{where}[{i}]", f"{value!r}: {problem}") from None
                raise
    combos = 1
    for values in raw.values():
        combos *= len(values)
    if combos > MAX_COMBINATIONS:
        raise error(src, "sweep", f"{combos} combinations; at most {MAX_COMBINATIONS}")
    out = []
    for combo in itertools.product(*raw.values()):
        params = dict(zip(raw, combo))
        sc = parse({**copy.deepcopy(base), "env": {**env, **params}}, src)
        out.append((params, sc.env_kwargs))
    return tuple(out)


def expand(scenario) -> list:
    """The scenarios a swept scenario stands for (itself if it has no sweep)."""
    runs = getattr(scenario, "sweep", ())
    if not runs:
        return [scenario]
    return [replace(scenario, name=run_name(scenario.name, params), env_kwargs=kwargs, sweep=(),
                    params=tuple(params.items())) for params, kwargs in runs]
