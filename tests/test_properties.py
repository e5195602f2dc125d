"""issue 9: property-based tests (Hypothesis) of every kind of user input: agent configs (as
dicts, `--set` strings and TOML files), actions, scenario files, track files and env
keyword sets. Valid input loads and runs; invalid input raises the project's own error type
naming the field, never anything else, never a hang (each example has a deadline; sizes
are kept small so that the file runs in seconds)."""

from __future__ import annotations

import dataclasses
import json
import math
import string
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import agents
import drivesim
from agents.config import CONFIG_CLASSES, parse_overrides, resolve_config

# derandomize: the same examples in every run (the suite is seeded); no example database in the tree
FAST = settings(max_examples=60, deadline=2000, suppress_health_check=[HealthCheck.too_slow], derandomize=True,
                database=None)
RUNS = settings(max_examples=8, deadline=20_000, suppress_health_check=[HealthCheck.too_slow], derandomize=True,
                database=None)

# -- values of every kind, of which TOML can hold all but None -------------------------------
finite = st.floats(-1e6, 1e6, allow_nan=False)
specials = st.sampled_from([0, -1, 1, 0.0, -0.5, 1e308, 2**64, float("nan"), float("inf"), -float("inf"), "", "x"])
scalars = st.one_of(specials, st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(string.ascii_letters + string.digits + " _-.", max_size=6))
values = st.one_of(scalars, st.lists(scalars, max_size=3))


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, (int, str)):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in data.items())


def write(text: str | bytes, suffix=".toml") -> Path:
    fh = tempfile.NamedTemporaryFile("wb", suffix=suffix, delete=False, dir=tempfile.gettempdir())
    with fh:
        fh.write(text.encode() if isinstance(text, str) else text)
    return Path(fh.name)


# -- agent configs ------------------------------------------------------------------------

def config_keys(algo):
    return [f.name for f in dataclasses.fields(CONFIG_CLASSES[algo])]


@st.composite
def config_dicts(draw):
    algo = draw(st.sampled_from(sorted(CONFIG_CLASSES)))
    keys = st.one_of(st.sampled_from(config_keys(algo)), st.text(string.ascii_lowercase + "_", min_size=1, max_size=8))
    return algo, draw(st.dictionaries(keys, values, max_size=4))


def assert_names_a_key(err: agents.ConfigError, algo: str, given_keys) -> None:
    message = str(err)
    named = [k for k in set(config_keys(algo)) | set(given_keys) if f"config key '{k}'" in message]
    assert named, message


@FAST
@given(config_dicts())
def test_any_config_dict_builds_or_is_a_config_error_naming_the_key(case):
    algo, values_ = case
    try:
        cfg = agents.make_config(algo, values_)
    except agents.ConfigError as err:
        assert_names_a_key(err, algo, values_)
    else:
        cfg.validate()
        for field in dataclasses.fields(cfg):
            value = getattr(cfg, field.name)
            assert not isinstance(value, float) or math.isfinite(value), (field.name, value)


@FAST
@given(config_dicts())
def test_any_config_file_loads_or_is_a_config_error_naming_the_file_or_key(case):
    algo, values_ = case
    path = write(to_toml(values_))
    try:
        resolve_config(algo, "CartPole-v1", path)
    except agents.ConfigError as err:
        assert str(path) in str(err) or any(f"config key '{k}'" in str(err) for k in set(config_keys(algo)) | set(values_))
    finally:
        path.unlink()


@FAST
@given(st.binary(max_size=64))
def test_any_bytes_as_a_config_file_are_a_config_error_naming_the_file(data):
    path = write(data)
    try:
        resolve_config("ppo", "CartPole-v1", path)
    except agents.ConfigError as err:
        assert str(path) in str(err) or "config key" in str(err)
    finally:
        path.unlink()


@FAST
@given(st.lists(st.text(string.printable, max_size=12), max_size=3))
def test_any_set_strings_parse_or_are_a_config_error(pairs):
    try:
        agents.make_config("hybrid", parse_overrides(pairs))
    except agents.ConfigError as err:
        assert "override" in str(err) or "config key" in str(err)


@st.composite
def small_valid_configs(draw):
    algo = draw(st.sampled_from(sorted(CONFIG_CLASSES)))
    values_ = {"hidden_sizes": draw(st.lists(st.integers(1, 16), min_size=1, max_size=2)),
               "gamma": draw(st.floats(0.5, 1.0)), "num_envs": draw(st.integers(1, 2)),
               "normalize_obs": draw(st.booleans()), "activation": draw(st.sampled_from(["tanh", "relu"]))}
    if algo in ("hybrid", "ppo"):
        n_steps = draw(st.integers(1, 16))
        values_.update(n_steps=n_steps, batch_size=draw(st.integers(1, n_steps * values_["num_envs"])),
                       n_epochs=draw(st.integers(1, 2)), lr=draw(st.floats(1e-5, 1e-2)))
    return algo, values_


@RUNS
@given(small_valid_configs())
def test_valid_configs_train(case):
    algo, values_ = case
    cfg = agents.make_config(algo, values_)
    result = agents.train("CartPole-v1", algo, seed=0, steps=32, config=cfg, progress=False, tensorboard=False)
    assert result.steps >= 32


# -- actions ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def drive_env():
    env = gym.make("drivesim/Track-v0", max_steps=10_000)
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


dtypes = st.one_of(hnp.floating_dtypes(), hnp.integer_dtypes(), hnp.complex_number_dtypes(), hnp.boolean_dtypes(),
                   hnp.unicode_string_dtypes(max_len=3))
array_actions = hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=2, max_side=3))
other_actions = st.one_of(st.none(), scalars, st.lists(st.one_of(scalars, st.lists(scalars, max_size=2)), max_size=3),
                          st.dictionaries(st.one_of(st.integers(0, 2), st.text(max_size=3)), finite, max_size=3),
                          st.tuples(st.complex_numbers(max_magnitude=2), finite))


@FAST
@given(st.one_of(array_actions, other_actions))
def test_any_action_steps_or_is_an_action_error(drive_env, action):
    if drive_env._needs_reset:
        drive_env.reset(seed=0)
    try:
        obs, reward, *_ = drive_env.step(action)
    except drivesim.ActionError as err:
        assert str(err).startswith("drivesim: action must be")
    else:
        a = np.asarray(action)
        assert a.dtype.kind in "biuf" and a.size == 2 and np.isfinite(a.astype(np.float64)).all()
        assert drive_env.observation_space.contains(obs) and math.isfinite(reward)


@FAST
@given(hnp.arrays(np.float32, 2, elements=st.floats(-1e3, 1e3, width=32)))
def test_every_finite_pair_of_numbers_is_a_valid_action(drive_env, action):
    if drive_env._needs_reset:
        drive_env.reset(seed=0)
    obs, *_ = drive_env.step(action)
    assert drive_env.observation_space.contains(obs)


# -- scenario files -------------------------------------------------------------------------

import scenarios  # noqa: E402
from scenarios.runner import run_scenario  # noqa: E402
from scenarios.spec import CRITERIA, SCENARIO_FIELDS  # noqa: E402

env_tables = st.dictionaries(st.sampled_from(["track", "friction", "max_steps", "num_rays", "sensor_noise", "fov",
                                              "policy_hz", "nonsense"]), values, max_size=3)
scenario_tables = st.fixed_dictionaries({}, optional={
    "description": st.one_of(st.text(string.ascii_letters + " \n", max_size=12), scalars),
    "seeds": st.one_of(st.lists(st.one_of(st.integers(-3, 3), scalars), max_size=3), scalars),
    "max_steps": values, "stop_after_laps": values, "xfail": values, "tags": values,
    "env": st.one_of(env_tables, scalars),
    "criteria": st.one_of(st.dictionaries(st.sampled_from(sorted(CRITERIA) + ["max_speed"]), values, max_size=2), scalars),
    "bogus": scalars,
})


@FAST
@given(scenario_tables)
def test_any_scenario_file_loads_or_is_a_scenario_error_naming_the_field(table):
    path = write(to_toml(table))
    try:
        sc = scenarios.load_scenario(path)
    except scenarios.ScenarioError as err:
        assert err.field, str(err)  # a field is named
        assert err.field.split(".")[0] in SCENARIO_FIELDS or "bogus" in err.field, str(err)
    else:
        assert sc.description.strip() and sc.seeds
    finally:
        path.unlink()


valid_scenarios = st.fixed_dictionaries({
    "description": st.just("a generated scenario"),
    "seeds": st.lists(st.integers(0, 1000), min_size=1, max_size=2, unique=True),
    "max_steps": st.integers(1, 40),
    "env": st.fixed_dictionaries({"track": st.sampled_from(drivesim.list_tracks() + ["random:12", "random:1000003"])},
                                 optional={"friction": st.floats(0.3, 1.5), "sensor_noise": st.floats(0.0, 0.5),
                                           "num_rays": st.integers(3, 24)}),
    "criteria": st.fixed_dictionaries({}, optional={"max_collisions": st.integers(0, 3), "min_progress": st.floats(0, 50)}),
})


@RUNS
@given(valid_scenarios)
def test_valid_scenario_files_load_and_run(table):
    path = write(to_toml(table))
    try:
        sc = scenarios.load_scenario(path)
    finally:
        path.unlink()
    result = run_scenario(sc, sc.seeds[0], "reference")
    assert result.status in ("pass", "fail"), result.error
    assert result.metrics["steps"] <= table["max_steps"]


@FAST
@given(st.binary(max_size=64))
def test_any_bytes_as_a_scenario_file_are_a_scenario_error(data):
    path = write(data)
    try:
        scenarios.load_scenario(path)
    except scenarios.ScenarioError as err:
        assert str(path) in str(err)
    finally:
        path.unlink()


# -- track files and env keyword sets (drivesim's EnvConfig and track loader) ----------------

from drivesim.config import EnvConfig, EnvConfigError  # noqa: E402

TRACK_FIELDS = ("name", "description", "width", "centerline", "smooth", "start", "obstacles", "track")
coordinates = st.one_of(finite, st.sampled_from([1e12, -1e12, 1e6, float("nan"), float("inf")]))
points = st.lists(st.one_of(st.lists(coordinates, min_size=2, max_size=2), st.lists(coordinates, max_size=3), scalars),
                  max_size=12)
obstacles = st.lists(st.one_of(st.fixed_dictionaries({}, optional={k: values for k in ("s", "offset", "length", "width",
                                                                                       "x", "y", "angle", "bogus")}),
                               scalars), max_size=2)
track_tables = st.fixed_dictionaries({}, optional={
    "name": st.one_of(st.text(string.ascii_lowercase, min_size=1, max_size=6), scalars),
    "description": st.one_of(st.text(max_size=8), scalars), "width": values, "centerline": st.one_of(points, scalars),
    "smooth": values, "obstacles": obstacles,
    "start": st.one_of(st.fixed_dictionaries({}, optional={"x": values, "y": values, "heading": values}), scalars),
    "bogus": scalars,
})


@st.composite
def ring_tracks(draw):
    """Valid tracks: a ring (an ellipse, a little noise) of 16 to 48 points, 8 to 14 m wide."""
    n = draw(st.integers(16, 48))
    rx = draw(st.floats(80, 250))
    ry = draw(st.floats(max(80, rx / 2), min(250, rx * 2)))
    noise = draw(st.lists(st.floats(-0.5, 0.5), min_size=n, max_size=n))
    pts = [[rx * math.cos(2 * math.pi * i / n) + e, ry * math.sin(2 * math.pi * i / n) + e] for i, e in enumerate(noise)]
    return {"name": "ring", "description": "a generated ring", "width": draw(st.floats(8, 14)), "centerline": pts}


def check_track_error(err: drivesim.TrackError, path: Path) -> None:
    message = str(err)
    assert any(f in message for f in TRACK_FIELDS), message


@FAST
@given(track_tables)
def test_any_track_file_loads_or_is_a_track_error_naming_the_field(table):
    path = write(to_toml(table))
    try:
        track = drivesim.load_track(path)
    except drivesim.TrackError as err:
        check_track_error(err, path)
    else:
        assert track.length > 0 and track.width > 0
    finally:
        path.unlink()


@FAST
@given(st.binary(max_size=64))
def test_any_bytes_as_a_track_file_are_a_track_error(data):
    path = write(data)
    try:
        drivesim.load_track(path)
    except drivesim.TrackError as err:
        assert path.name in str(err)
    finally:
        path.unlink()


@RUNS
@given(ring_tracks(), st.integers(0, 2**31))
def test_valid_track_files_load_and_drive(table, seed):
    path = write(to_toml(table))
    try:
        env = gym.make("drivesim/Track-v0", track=str(path), max_steps=30)
        obs, _ = env.reset(seed=seed)
        driver = drivesim.ReferenceDriver(env)
        for _ in range(30):
            obs, reward, terminated, truncated, _ = env.step(driver(obs))
            assert env.observation_space.contains(obs) and math.isfinite(reward)
            if terminated or truncated:
                break
        env.close()
    finally:
        path.unlink()


SETTINGS = [f.name for f in dataclasses.fields(EnvConfig) if f.name not in ("render_mode",)]
env_kwargs = st.dictionaries(st.one_of(st.sampled_from(SETTINGS), st.sampled_from(["nonsense", "Friction"])),
                             st.one_of(values, st.sampled_from(["oval", "random:-1", "random:5", "hairpins", "mild"])),
                             max_size=3)


@FAST
@given(env_kwargs, st.sampled_from(["drivesim/Track-v0", "drivesim/RandomTrack-v0"]))
def test_any_env_keywords_make_an_env_or_an_env_config_error_naming_the_key(kwargs, env_id):
    try:
        env = gym.make(env_id, **kwargs)
    except EnvConfigError as err:
        assert err.key is not None and (err.key.split(".")[0] in kwargs or err.key in SETTINGS), (str(err), kwargs)
    else:
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.zeros(2, np.float32))
        assert env.observation_space.contains(obs)
        env.close()
