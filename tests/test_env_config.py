"""EnvConfig owns drivesim's settings: every field is checked in one place, and a wrong value
fails naming the key, in a scenario file (``env.<key>``) and in ``gymnasium.make`` alike;
highway-env settings are checked once too; the docs' keyword tables are EnvConfig's."""

import dataclasses
from pathlib import Path

import gymnasium as gym
import pytest

import drivesim
import scenarios
from drivesim.config import EnvConfig, EnvConfigError, Flag, TABLE_BEGIN, TABLE_END, markdown_table, update_docs
from scenarios import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parent.parent
FIELDS = [f.name for f in dataclasses.fields(EnvConfig)]


def wrong_type_values(field: str) -> list:
    """Values of a type the field does not take (booleans are not numbers here)."""
    flag = isinstance(next(f for f in dataclasses.fields(EnvConfig) if f.name == field).metadata["check"], Flag)
    return ["yes", {"a": 1}] if flag else [True, {"a": 1}]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, int):
        return str(v)
    return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"


def test_every_field_is_tested_and_documented():
    assert len(FIELDS) >= 20
    for f in dataclasses.fields(EnvConfig):
        assert f.metadata["doc"] and f.metadata["check"].describe(), f.name


@pytest.mark.parametrize("field", FIELDS)
def test_a_wrong_type_in_a_scenario_file_names_env_field(tmp_path, field):
    for i, value in enumerate(wrong_type_values(field)):
        track = "" if field == "track" else 'track = "oval"\n'
        p = tmp_path / f"bad{i}.toml"
        p.write_text(f'description = "x"\n[env]\n{track}{field} = {toml_value(value)}\n')
        with pytest.raises(ScenarioError) as info:
            load_scenario(p)
        assert info.value.field == f"env.{field}", (value, str(info.value))
        assert str(p) in str(info.value)


@pytest.mark.parametrize("field", FIELDS)
def test_a_wrong_type_in_the_env_names_the_field(field):
    makers = [drivesim.DriveEnv]
    if field != "render_mode":  # gymnasium.make reads render_mode itself before the env sees it
        makers.append(lambda **kw: gym.make("drivesim/Track-v0", **kw))
    for make in makers:
        for value in wrong_type_values(field):
            with pytest.raises(EnvConfigError) as info:
                make(**{field: value})
            assert info.value.key == field and field in str(info.value)
            assert isinstance(info.value, ValueError)


def test_the_drifted_case_contact_penalty_fails_at_loading(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('description = "x"\n[env]\ntrack = "oval"\ncontact_penalty = "abc"\n')
    with pytest.raises(ScenarioError, match="env.contact_penalty.*finite number"):
        load_scenario(p)


def test_unknown_keys_name_the_key():
    with pytest.raises(TypeError, match="'num_ray'") as info:
        gym.make("drivesim/Track-v0", num_ray=8)
    assert info.value.key == "num_ray"  # kept through gymnasium's re-raise
    with pytest.raises(EnvConfigError) as info:
        drivesim.check_env_kwargs("drivesim/RandomTrack-v0", {"track": "oval"})
    assert info.value.key == "track"


def test_config_is_frozen_and_replace_revalidates():
    cfg = EnvConfig(friction=[0.5, 0.9], num_rays=8)
    assert cfg.friction == (0.5, 0.9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.num_rays = 4
    with pytest.raises(EnvConfigError) as info:
        dataclasses.replace(cfg, num_rays=0)
    assert info.value.key == "num_rays"


def test_track_obstacles_and_start_problems_name_their_key():
    for kwargs, key in [({"track": "nope"}, "track"),
                        ({"obstacles": [{"s": 10.0, "size": 2.0}]}, "obstacles"),
                        ({"obstacles": [{"s": 0.0, "offset": 0.0, "length": 2.0, "width": 2.0}]}, "obstacles"),
                        ({"start": (0.0, 30.0, 0.0)}, "start")]:
        with pytest.raises(drivesim.TrackError) as info:
            gym.make("drivesim/Track-v0", **kwargs)
        assert info.value.key == key, kwargs


def test_highway_env_settings_are_checked_once(tmp_path):
    p = tmp_path / "hw.toml"
    p.write_text('description = "x"\n[env]\nid = "scenario/highway-v0"\nconfig = {lanes_cont = 3}\n')
    with pytest.raises(ScenarioError, match="lanes_count") as info:
        load_scenario(p)
    assert info.value.field == "env.config.lanes_cont"
    from scenarios.highway import HighwaySettingError

    with pytest.raises(HighwaySettingError) as err:
        gym.make("scenarios:scenario/highway-v0", config={"lanes_cont": 3})
    assert err.value.key == "config.lanes_cont"
    p.write_text('description = "x"\n[env]\nid = "scenario/highway-v0"\nconfig = {lanes_count = 2}\nlidar_cells = 0\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert info.value.field == "env.lidar_cells"
    p.write_text('description = "x"\n[env]\nid = "scenario/highway-v0"\nconfig = {lanes_count = 2}\n')
    assert load_scenario(p).env_kwargs == {"config": {"lanes_count": 2}}
    assert scenarios.get_scenario("highway").env_kwargs == {}


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md"])
def test_docs_keyword_tables_are_envconfigs(doc):
    text = (ROOT / doc).read_text(encoding="utf-8")
    assert TABLE_BEGIN in text and TABLE_END in text
    assert update_docs(text) == text, f"{doc}'s keyword table differs: run scripts/update_docs_tables.py"
    for name in FIELDS:
        assert f"| `{name}` |" in text
    assert markdown_table() in text
    assert markdown_table().strip() in drivesim.DriveEnv.__doc__.replace("    ", "")


def test_the_scenario_file_example_in_specs_docstring_loads(tmp_path):
    import textwrap

    import scenarios.spec

    doc = scenarios.spec.__doc__
    example = doc.split("A scenario file (``scenarios/builtin/*.toml`` for the built-in ones)::", 1)[1]
    example = textwrap.dedent(example.split("A highway-env scenario", 1)[0])
    p = tmp_path / "example.toml"
    p.write_text(example)
    sc = load_scenario(p)
    assert sc.name == "slalom" and sc.env_kwargs["obstacles"] and sc.criteria["min_laps"] == 1
