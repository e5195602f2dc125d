"""A drivesim env's settings: :class:`EnvConfig`, the one owner of every keyword argument.

Every field is a keyword argument of ``gymnasium.make("drivesim/Track-v0", ...)``; its
default, its valid values and its meaning live in the field's declaration below, and
nowhere else: the env's docstring, the README's and ``docs/architecture.md``'s keyword
tables are :func:`markdown_table` (the docs are tested against it), and ``scenarios``
validates a scenario file's ``[env]`` table by building an ``EnvConfig``.

Building one validates it (``EnvConfig(**kwargs)`` or :meth:`EnvConfig.from_kwargs`): a bad
value raises :class:`EnvConfigError` naming the key (``err.key``), an unknown keyword
:class:`UnknownSettingError` (also a ``TypeError``, as for any unexpected keyword). The
config is frozen; ``dataclasses.replace(cfg, friction=0.7)`` gives a new, validated one.

What the config does *not* check: whether a track file is valid and whether obstacles and
the start pose fit on the track; :func:`drivesim.world.resolve_track` does (the same error
type, with ``key`` ``"track"``, ``"obstacles"`` or ``"start"``).

Why this module is long: it is the one schema of every setting, each field with its check and
its documentation beside it; split, a setting's rules would live apart from its declaration.
"""

from __future__ import annotations

import math
import os
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Mapping

import numpy as np

from .sensors import RAY_LAYOUTS
from .tracks import GENERATORS, Obstacle, Track, TrackError, parse_start, split_generated

__all__ = ["EnvConfig", "EnvConfigError", "EXTRA_READINGS", "extra_readings", "UnknownSettingError", "markdown_table", "OBSERVATION_SETTINGS",
           "observation_settings", "readings_mismatch"]


class EnvConfigError(ValueError):
    """A drivesim setting with a bad value. ``key`` names the setting, ``value`` is what was
    given and ``problem`` says what is wrong; the message is ``drivesim: key=value: problem``."""

    def __init__(self, key: str, value: Any, problem: str, message: str | None = None):
        self.key = key
        self.value = value
        self.problem = problem
        super().__init__(message or f"drivesim: {key}={value!r}: {problem}")


class UnknownSettingError(EnvConfigError, TypeError):
    """A keyword that this env does not accept (a ``TypeError``, like any unexpected keyword).

    ``gymnasium.make`` re-raises a ``TypeError`` as ``type(err)(message)``: built from a
    message alone, ``key`` is taken from the original error it chains (``__cause__``)."""

    def __init__(self, key: str, value: Any = None, problem: str | None = None, message: str | None = None):
        if problem is None:  # gymnasium.make's re-raise: one message
            TypeError.__init__(self, key)
            self.key = self.value = None
            self.problem = key
            return
        super().__init__(key, value, problem, message)

    def __getattribute__(self, name: str) -> Any:
        value = super().__getattribute__(name)
        if value is None and name in ("key", "value"):
            cause = super().__getattribute__("__cause__")
            if isinstance(cause, EnvConfigError):
                return getattr(cause, name)
        return value


# -- the checks of single values: each returns the normalised value or raises EnvConfigError --------

def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


@dataclass(frozen=True)
class Real:
    """A finite number in ``[lo, hi]`` (``lo_open``: ``lo`` itself excluded), made a float."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False

    def __call__(self, key: str, v: Any) -> float:
        if not _is_real(v) or not math.isfinite(v):
            raise EnvConfigError(key, v, "must be a finite number")
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            raise EnvConfigError(key, v, f"must be {'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None and v > self.hi:
            raise EnvConfigError(key, v, f"must be <= {self.hi:g}")
        return float(v)

    def describe(self) -> str:
        if self.lo is not None and self.hi is not None:
            return f"number, {self.lo:g}{' (excluded)' if self.lo_open else ''} to {self.hi:g}"
        lo = "" if self.lo is None else f"{'>' if self.lo_open else '>='} {self.lo:g}"
        hi = "" if self.hi is None else f"<= {self.hi:g}"
        return "number" + (f", {lo}" if lo else "") + (f", {hi}" if hi else "")


@dataclass(frozen=True)
class Integer:
    """An integer in ``[lo, hi]``, made an int."""

    lo: int
    hi: int

    def __call__(self, key: str, v: Any) -> int:
        if not _is_int(v):
            raise EnvConfigError(key, v, "must be an integer")
        if v < self.lo:
            raise EnvConfigError(key, v, f"must be >= {self.lo}")
        if v > self.hi:
            raise EnvConfigError(key, v, f"must be <= {self.hi:,}")
        return int(v)

    def describe(self) -> str:
        return f"integer, {self.lo} to {self.hi:,}"


@dataclass(frozen=True)
class Choice:
    """One of ``values``."""

    values: tuple

    def __call__(self, key: str, v: Any) -> Any:
        if isinstance(v, (bool, np.bool_)) or v not in self.values:
            raise EnvConfigError(key, v, "must be " + " or ".join(repr(x) for x in self.values))
        return v

    def describe(self) -> str:
        return ", ".join(f"`{x!r}`" for x in self.values)


@dataclass(frozen=True)
class Flag:
    """True or False."""

    def __call__(self, key: str, v: Any) -> bool:
        if not isinstance(v, (bool, np.bool_)):
            raise EnvConfigError(key, v, "must be True or False")
        return bool(v)

    def describe(self) -> str:
        return "`True`, `False`"


class Custom:
    """A check written as a function ``(key, value) -> normalised value``, described in words."""

    def __init__(self, check: Callable[[str, Any], Any], description: str):
        self.check = check
        self.description = description

    def __call__(self, key: str, v: Any) -> Any:
        return self.check(key, v)

    def describe(self) -> str:
        return self.description


def _check_track(key: str, v: Any) -> Any:
    if not (v is None or isinstance(v, (str, os.PathLike, Track))):
        raise EnvConfigError(key, v, "must be a built-in name, a path to a .toml file, a Track, 'random:SEED', "
                             "'switchback:SEED' or 'fast:SEED'")
    generated = split_generated(v) if isinstance(v, str) else None
    if generated is not None:
        kind, seed_text = generated
        try:
            seed = int(seed_text)
        except ValueError:
            seed = -1
        if not 0 <= seed < MAX_SEED:
            raise EnvConfigError(key, v, f"must be '{kind}:SEED' with an integer SEED, 0 <= SEED < 2**63")
    return v


def _check_obstacles(key: str, v: Any) -> Any:
    if v is None or isinstance(v, (Mapping, Obstacle)):
        return v
    if not isinstance(v, (list, tuple)) or not all(isinstance(ob, (Mapping, Obstacle)) for ob in v):
        raise EnvConfigError(key, v, "must be a list of tables in the track-file format (x, y or s, offset; "
                             "length, width, angle)")
    return v


def _check_start(key: str, v: Any) -> Any:
    if v is None:
        return v
    try:
        parse_start("start", v)
    except TrackError as err:
        raise EnvConfigError(key, v, str(err).split(": ", 1)[-1]) from None
    return v


def _check_friction(key: str, v: Any) -> Any:
    why = f"must be a number > 0 and <= {MAX_FRICTION:g}, or (low, high) with 0 < low <= high <= {MAX_FRICTION:g}"
    if isinstance(v, (tuple, list)):
        if not (len(v) == 2 and all(_is_real(x) and math.isfinite(x) for x in v) and 0 < v[0] <= v[1] <= MAX_FRICTION):
            raise EnvConfigError(key, v, why)
        return float(v[0]), float(v[1])
    if not _is_real(v) or not math.isfinite(v) or not 0 < v <= MAX_FRICTION:
        raise EnvConfigError(key, v, why)
    return float(v)


def _check_randomize(key: str, v: Any) -> Any:
    from .randomize import Randomization  # imported here: randomize's errors are this module's

    return Randomization.parse(v)


def _check_traffic(key: str, v: Any) -> Any:
    """The form only (an int or a list of tables); the cars are checked against the track by
    :func:`drivesim.world.resolve_traffic`."""
    if v is None:
        return v
    if _is_int(v):
        if not 0 <= v <= 256:
            raise EnvConfigError(key, v, "must be a number of cars between 0 and 256, or a list of tables")
        return int(v)
    if isinstance(v, (list, tuple)) and all(isinstance(c, Mapping) for c in v):
        return tuple(dict(c) for c in v)
    raise EnvConfigError(key, v, "must be an int (cars spread around the track) or a list of tables "
                         "{s, offset, speed, behaviour, ...}")


def _check_render_size(key: str, v: Any) -> tuple[int, int]:
    rs = (int(v), int(v)) if _is_int(v) else v
    if (not isinstance(rs, (tuple, list)) or len(rs) != 2
            or not all(_is_int(x) and 16 <= x <= 4096 for x in rs)):
        raise EnvConfigError(key, v, "must be an int or (width, height), each 16..4096 pixels")
    return int(rs[0]), int(rs[1])


def _check_seed_range(key: str, v: Any) -> tuple[int, int]:
    if (not isinstance(v, (tuple, list)) or len(v) != 2 or not all(_is_int(x) for x in v)
            or not 0 <= v[0] < v[1] <= MAX_SEED):
        raise EnvConfigError(key, v, "must be (low, high) integers with 0 <= low < high <= 2**63")
    return int(v[0]), int(v[1])


def _check_generator(key: str, v: Any) -> tuple[tuple[str, float], ...]:
    """A generator's name, or a table of weights: ``((name, weight), ...)`` with positive weights."""
    if isinstance(v, str):
        v = {v: 1.0}
    if isinstance(v, (tuple, list)) and all(isinstance(p, (tuple, list)) and len(p) == 2 for p in v):
        v = dict(v)  # the normalised form given back
    if not isinstance(v, Mapping) or not v:
        raise EnvConfigError(key, v, f"must be a generator's name ({', '.join(map(repr, GENERATORS))}) or a table of "
                             "weights such as {random = 3, switchback = 1}")
    out = []
    for name, weight in v.items():
        if name not in GENERATORS:
            raise EnvConfigError(key, v, f"unknown generator {name!r} (known: {', '.join(map(repr, GENERATORS))})")
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight) or weight < 0:
            raise EnvConfigError(key, v, f"the weight of {name!r} must be a finite number >= 0, got {weight!r}")
        if weight > 0:
            out.append((name, float(weight)))
    if not out:
        raise EnvConfigError(key, v, "needs at least one generator with a weight above 0")
    return tuple(sorted(out, key=lambda p: GENERATORS.index(p[0])))


#: generator seeds are numpy int64s
MAX_SEED = 2**63
#: the largest tyre grip multiplier (racing slicks are about 1.7 on dry asphalt)
MAX_FRICTION = 5.0
#: the largest magnitude of a reward term: keeps episode returns far from float overflow
MAX_REWARD = 1e6


def setting(default: Any, check, doc: str):
    """A field of :class:`EnvConfig`: its default, its check and its documentation."""
    return field(default=default, metadata={"check": check, "doc": doc})


@dataclass(frozen=True)
class EnvConfig:
    """Settings of a drivesim env; every field is a keyword argument of ``gymnasium.make``.

    SI units: metres, seconds; angles in degrees where noted. Each field's meaning and valid
    values are in its declaration (``markdown_table()`` tables them all).
    """

    track: Any = setting("oval",
                         Custom(_check_track, "name, `.toml` path, `Track`, `\"random:SEED\"`, `\"switchback:SEED\"` or `\"fast:SEED\"` (0 <= SEED < 2**63)"),
                         "built-in track name, path to a `.toml` track file, a `drivesim.tracks.Track`, or a "
                         "generated one: `\"random:SEED\"` (star-shaped), `\"switchback:SEED\"` (hairpins in a "
                         "row) or `\"fast:SEED\"` (long sweeping bends, `generate_fast_track`); not accepted by "
                         "`RandomTrack-v0` (which draws one at every reset)")
    obstacles: Any = setting(None, Custom(_check_obstacles, "list of tables"),
                             "extra box obstacles, in the track-file format (`x, y` or `s, offset`; "
                             "`length, width, angle`); each must stand on the track and leave 2 m beside it")
    start: Any = setting(None, Custom(_check_start, "`(x, y, heading)` or `{x, y, heading}`"),
                         "start pose override: `(x, y, heading_degrees)` or `{\"x\":, \"y\":, \"heading\":}`")
    traffic: Any = setting(None, Custom(_check_traffic, "int 0..256, or list of tables"),
                           "traffic cars: an int N (spread evenly round the track, default behaviour) or a list "
                           "of tables `{s, offset, speed, behaviour, ...}` (see `drivesim.traffic`); replaces "
                           "the track file's `traffic`; `None` keeps the track file's")
    ray_hit_info: bool = setting(False, Flag(), "add to the observation, per ray, what it hit (0 nothing, 1/3 wall, "
                                                "2/3 obstacle, 1 car) and a car's closing speed / 50 m/s")
    observe_motion: bool = setting(False, Flag(), "add to the observation what an IMU and the drive-by-wire "
                                                  "controller report: yaw rate / 3 rad/s, sideways (slip) velocity / "
                                                  "10 m/s, and the last commanded steering and throttle (before "
                                                  "any `action_delay`)")
    observe_grip: bool = setting(False, Flag(), "add to the observation the road-friction estimate a car's "
                                                "stability control reports: the tyre grip multiplier in use / 2 "
                                                "(0.5 = dry asphalt, 0.15 = packed snow), clipped to [0, 1]")
    observe_route: bool = setting(False, Flag(), "add to the observation the road ahead as a navigation map gives it "
                                                 "(see `drivesim.route`): the lateral offset from the centreline / half "
                                                 "the width, and the sharpest curvature in 13 bands from 0 to 200 m ahead")
    observe_objects: int = setting(0, Integer(0, 32), "add to the observation the nearest N boxes and traffic cars as a "
                                                      "perception stack's object list gives them (see "
                                                      "`drivesim.objects`): per object what it is, the gap along the "
                                                      "road, its edges across it and its speed; 0 = none")
    observe_width: bool = setting(False, Flag(), "add to the observation the road's width as the map gives it: metres "
                                                 "/ 20, clipped to [0, 1] (whether a car ahead can be passed hangs on "
                                                 "decimetres of it, which the rays give only through their noise)")
    observe_pass_plan: bool = setting(False, Flag(), "add to the observation a planner's advice for the traffic: how "
                                                     "far across (m / 10, + = left) to move to pass the car ahead, "
                                                     "from the cars in sight as the reference driver's memoryless "
                                                     "pass plans it (`PASS_PLAN_DRIVER` in `drivesim.env`); the "
                                                     "cars' true places, not the noisy object list's")
    object_range: float = setting(0.0, Real(0.0, 1000.0), "how far ahead the object list (`observe_objects`) reaches, "
                                                          "metres (the normalising constant of its gaps), as a radar's "
                                                          "range may exceed the rays'; 0 = `ray_range`")
    friction: Any = setting(1.0, Custom(_check_friction, "number, 0 (excluded) to 5, or `(low, high)` within it"),
                            "tyre grip multiplier (1.0 = dry asphalt, ~0.7 wet, ~0.2 ice), or `(low, high)`: "
                            "a value drawn uniformly from `self.np_random` at every reset (domain "
                            "randomisation); the value in use is `info[\"friction\"]`")
    sensor_noise: float = setting(0.0, Real(0.0, 100.0),
                                  "standard deviation of the Gaussian noise added to each ray distance, metres")
    sensor_dropout: float = setting(0.0, Real(0.0, 1.0), "probability that a ray reads maximum range at a step")
    num_rays: int = setting(16, Integer(1, 1024), "number of range rays")
    fov: float = setting(240.0, Real(0.0, 360.0, lo_open=True),
                         "field of view of the rays, degrees, centred on the heading (360 = all round)")
    ray_range: float = setting(50.0, Real(0.0, 1000.0, lo_open=True),
                               "ray length, metres (the normalising constant of the ray readings)")
    ray_layout: str = setting("uniform", Choice(RAY_LAYOUTS),
                              "`\"uniform\"` (rays evenly spread over `fov`) or `\"forward\"` (packed ahead, 0.35 of "
                              "the even spacing there and 2.3 times it at the edges: a small box far ahead falls "
                              "between evenly spread rays)")
    max_steps: int = setting(2000, Integer(1, 10_000_000), "truncation after this many policy steps")
    physics_hz: float = setting(60.0, Real(10.0, 1000.0),
                                "physics rate (sub-steps per second); a whole multiple of `policy_hz`")
    policy_hz: float = setting(20.0, Real(1.0, 1000.0),
                               "policy (action) rate, steps per second; also the render frame rate")
    terminate_on_collision: bool = setting(True, Flag(),
                                           "end the episode when the car touches a wall or obstacle")
    collision_penalty: float = setting(10.0, Real(-MAX_REWARD, MAX_REWARD),
                                       "reward subtracted for each new contact with a wall or obstacle")
    contact_penalty: float = setting(0.0, Real(-MAX_REWARD, MAX_REWARD),
                                     "reward subtracted at every step that ends with the car touching a wall or "
                                     "obstacle (with `terminate_on_collision=False`: riding along a wall costs more "
                                     "than one contact)")
    progress_reward: float = setting(100.0, Real(-MAX_REWARD, MAX_REWARD),
                                     "reward for driving one full track length forward (scaled per metre of progress)")
    time_penalty: float = setting(0.0, Real(-MAX_REWARD, MAX_REWARD), "reward subtracted at every step")
    action_delay: int = setting(0, Integer(0, 1000), "actuator delay in policy steps: each action takes effect this "
                                                     "many steps later (zeros before the first ones arrive)")
    start_noise: float = setting(1.0, Real(0.0, 4.0), "scale of the random start perturbation drawn at reset: up to "
                                                      "+-0.5 m sideways and +-3 degrees of heading at 1.0; 0 starts "
                                                      "exactly at the start pose")
    randomize: Any = setting("none", Custom(_check_randomize, "`\"none\"`, `\"mild\"`, `\"full\"` or a table of "
                                                              "ranges"),
                             "domain randomisation: track width, friction, sensor noise and dropout, actuator "
                             "delay, obstacles (and traffic) drawn at every reset, reproducibly; `\"none\"` draws "
                             "nothing; the ranges and what they stand for are in `drivesim.randomize`; what was "
                             "drawn is `info[\"randomization\"]`")
    render_mode: str | None = setting(None, Choice((None, "rgb_array")), "`None` or `\"rgb_array\"`")
    render_size: Any = setting(400, Custom(_check_render_size, "int or `(width, height)`, 16..4096"),
                               "frame size in pixels: an int (square) or `(width, height)`; even numbers suit "
                               "video")
    render_view: str = setting("track", Choice(("track", "chase")),
                               "`\"track\"` (the whole track) or `\"chase\"` (follows the car, heading up)")
    track_seed_range: Any = setting((0, 1_000_000), Custom(_check_seed_range, "`(low, high)` integers, 0 <= low < high <= 2**63"),
                                    "`RandomTrack-v0` only: generator seeds are drawn from `[low, high)`")
    track_generator: Any = setting(
        "random", Custom(_check_generator, "`\"random\"`, `\"switchback\"`, `\"fast\"` or a table of weights"),
        "`RandomTrack-v0` only: what draws each track: `\"random\"` (star-shaped, `generate_track`), "
        "`\"switchback\"` (hairpins in a row, `drivesim.switchback`), `\"fast\"` (fast circuits of long "
        "sweeping bends, `generate_fast_track`), or a table of weights such as "
        "`{random = 3, switchback = 1}` (one generator drawn per reset, then its seed)")

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, f.metadata["check"](f.name, getattr(self, f.name)))
        given = {f.name for f in fields(self) if getattr(self, f.name) != f.default}
        clash = sorted(self.randomize.overridden_settings() & given)
        if clash:
            key = clash[0]
            raise EnvConfigError(key, getattr(self, key), f"is drawn at every reset by randomize="
                                 f"{self.randomize.name!r} as well; give it in one place (e.g. "
                                 f"randomize={{\"base\": ..., \"{key}\": [low, high]}})")
        ratio = self.physics_hz / self.policy_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise EnvConfigError("physics_hz", self.physics_hz, f"must be a whole multiple of policy_hz={self.policy_hz:g}")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any], env_id: str = "drivesim") -> "EnvConfig":
        """The validated config of ``gymnasium.make``'s keyword arguments; an unknown keyword
        raises :class:`UnknownSettingError` naming it."""
        names = cls.names()
        for key in kwargs:
            if key not in names:
                raise UnknownSettingError(key, kwargs[key], "unknown keyword argument",
                                          f"{env_id}: unknown keyword argument {key!r} (valid: {', '.join(names)})")
        return cls(**kwargs)


#: the settings of the car's sensors, which shape the observation and change nothing in the world:
#: a policy trained with them needs them on every env it drives (``drivesim regress``/``eval`` add them)
OBSERVATION_SETTINGS = ("ray_hit_info", "observe_motion", "observe_grip", "observe_route", "observe_objects",
                        "observe_width", "observe_pass_plan", "object_range", "num_rays", "fov", "ray_range", "ray_layout")
_DEFAULTS = {f.name: f.default for f in fields(EnvConfig) if f.name in OBSERVATION_SETTINGS}
#: the observation settings that append readings after the rays and the car's own three
#: (``drive_spaces`` sizes them); the batched fast path and ``parallel_env`` give none of them
EXTRA_READINGS = ("ray_hit_info", "observe_motion", "observe_grip", "observe_route", "observe_objects", "observe_width",
                  "observe_pass_plan")


def extra_readings(config: EnvConfig) -> dict[str, Any]:
    """The :data:`EXTRA_READINGS` that ``config`` turns on, with their values."""
    return {k: getattr(config, k) for k in EXTRA_READINGS if getattr(config, k) != _DEFAULTS[k]}


def observation_settings(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`OBSERVATION_SETTINGS` among ``env_kwargs`` that are set and on (e.g. a checkpoint's)."""
    return {k: env_kwargs[k] for k in OBSERVATION_SETTINGS if env_kwargs.get(k)}


def readings_mismatch(trained_with: Mapping[str, Any], config: EnvConfig) -> str | None:
    """Why an env of ``config`` does not give a policy trained with the settings ``trained_with``
    (e.g. a checkpoint's env kwargs) the readings it learned on, or None when it does. Some
    (``ray_layout``, ``fov``, ``ray_range``) keep the observation's shape, so a mismatch would pass
    every space check and the policy would drive blind."""
    for key in OBSERVATION_SETTINGS:
        want, have = trained_with.get(key, _DEFAULTS[key]), getattr(config, key)
        if want != have:
            return f"trained with {key}={want!r}, but the env has {key}={have!r}"
    return None


def _default_text(f) -> str:
    value = f.default if f.default is not MISSING else None
    return f"`{value!r}`"


def markdown_table() -> str:
    """Every setting as a Markdown table: keyword, default, valid values, meaning."""
    rows = ["| keyword | default | valid values | meaning |", "|---|---|---|---|"]
    for f in fields(EnvConfig):
        rows.append(f"| `{f.name}` | {_default_text(f)} | {f.metadata['check'].describe()} | {f.metadata['doc']} |")
    return "\n".join(rows) + "\n"


#: the generated table sits between these two lines in README.md and docs/architecture.md
TABLE_BEGIN = "<!-- EnvConfig table: generated by `python scripts/update_docs_tables.py`; do not edit -->"
TABLE_END = "<!-- end of EnvConfig table -->"


def update_docs(text: str) -> str:
    """``text`` with the block between :data:`TABLE_BEGIN` and :data:`TABLE_END` replaced by
    :func:`markdown_table`."""
    head, sep, rest = text.partition(TABLE_BEGIN)
    if not sep or TABLE_END not in rest:
        raise ValueError("no EnvConfig table markers in the text")
    _, _, tail = rest.partition(TABLE_END)
    return f"{head}{TABLE_BEGIN}\n{markdown_table()}{TABLE_END}{tail}"
