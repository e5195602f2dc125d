"""Drivers: what drives a scenario.

A *policy* is any callable ``obs -> action``; a *driver factory* is a callable
``env -> policy`` (a policy with a ``reset()`` method is reset at every episode). A driver
spec, resolved inside each worker process so that it need only be picklable, is one of:

- ``"reference"``: drivesim's ``ReferenceDriver(env)`` on drivesim envs, the
  :class:`scenarios.highway.LaneFollower` on highway-env ones;
- ``"random"``: uniform random actions, seeded by the run's seed;
- ``"zero"``: all-zero actions (a car that never moves);
- a :class:`Driver` (a name and a picklable factory), or any picklable factory
  ``env -> policy`` (named by its ``driver_name`` attribute, else ``"custom"``).

``scenarios`` never imports ``agents``: a checkpoint driver is a factory the caller
passes in (the CLI passes ``Driver("checkpoint", partial(load, path))``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

BUILTIN_DRIVERS = ("reference", "random", "zero")


class NotApplicable(Exception):
    """Raised by a driver factory for an env it cannot drive (another observation or action
    space, a family it has no driver for): the run is reported as N/A and skipped, not as
    an error."""


@dataclass(frozen=True)
class Driver:
    name: str
    factory: Callable[..., Callable]  # factory(env) -> policy
    #: drivesim env keywords the driver's observation needs (e.g. ``(("observe_motion", True),)``
    #: for a policy trained with it), added to every drivesim scenario's env; they add readings
    #: to the observation and change nothing in the world
    drivesim_settings: tuple[tuple[str, Any], ...] = ()

    def __call__(self, env):
        return self.factory(env)


def driver_env_settings(spec: Any, scenario) -> dict[str, Any]:
    """The env keywords that driver ``spec`` adds to ``scenario``'s env (see :class:`Driver`)."""
    if isinstance(spec, Driver) and spec.drivesim_settings and scenario.family == "drivesim":
        return dict(spec.drivesim_settings)
    return {}


class RandomPolicy:
    def __init__(self, action_space, seed: int = 0):
        self.space = action_space
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, obs) -> np.ndarray:
        low = np.asarray(self.space.low, dtype=np.float64)
        high = np.asarray(self.space.high, dtype=np.float64)
        return self.rng.uniform(low, high).astype(self.space.dtype)


class ZeroPolicy:
    def __init__(self, action_space):
        self.action = np.zeros(action_space.shape, dtype=action_space.dtype)

    def __call__(self, obs) -> np.ndarray:
        return self.action.copy()


def env_family(env) -> str:
    module = type(env.unwrapped).__module__
    if module.startswith("drivesim"):
        return "drivesim"
    if module.startswith("highway_env") or module.startswith("scenarios.highway"):
        return "highway-env"
    return "other"


def reference_driver(env):
    family = env_family(env)
    if family == "drivesim":
        import drivesim

        return drivesim.ReferenceDriver(env)
    if family == "highway-env":
        from scenarios.highway import LaneFollower

        return LaneFollower(env)
    raise NotApplicable(f"no reference driver for {type(env.unwrapped).__name__}")


def driver_name(spec: Any) -> str:
    if isinstance(spec, str):
        return spec
    if isinstance(spec, Driver):
        return spec.name
    if isinstance(spec, tuple) and spec:
        return str(spec[0])
    return str(getattr(spec, "driver_name", "custom"))


def check_driver(spec: Any) -> None:
    if isinstance(spec, str) and spec not in BUILTIN_DRIVERS:
        raise ValueError(f"unknown driver {spec!r}; built-in drivers: {', '.join(BUILTIN_DRIVERS)}")
    if isinstance(spec, tuple) and (not spec or spec[0] not in ("random", "reference", "zero")):
        raise ValueError(f"unknown driver spec {spec!r}")
    if not isinstance(spec, (str, tuple)) and not callable(spec):
        raise ValueError(f"a driver is a name ({', '.join(BUILTIN_DRIVERS)}) or a factory env -> policy, got {spec!r}")


def make_policy(spec: Any, env, seed: int = 0) -> Callable:
    """Resolve a driver spec into a policy for ``env`` (inside the worker)."""
    if isinstance(spec, tuple):
        name, *args = spec
        if name == "random":
            return RandomPolicy(env.action_space, seed=int(args[0]) * 1_000_003 + seed if args else seed)
        spec = name
    if spec == "reference":
        return reference_driver(env)
    if spec == "random":
        return RandomPolicy(env.action_space, seed=seed)
    if spec == "zero":
        return ZeroPolicy(env.action_space)
    if callable(spec):
        return spec(env)
    raise ValueError(f"unknown driver {spec!r}")
