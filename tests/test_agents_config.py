"""Typed configs: TOML, overrides, presets, and errors that name the key."""

import inspect

import pytest

import agents
from agents.config import (ACConfig, ConfigError, HybridConfig, PPOConfig, load_toml, make_config, parse_overrides,
                           preset_path, resolve_config)


def test_defaults_are_valid_for_every_algorithm():
    for algo in agents.ALGORITHMS:
        make_config(algo).validate()


def test_the_algorithm_names_are_one_list():
    from agents.algorithms import AGENT_CLASSES
    from agents.validate import run_validation
    from drivesim_cli import build_parser

    assert agents.ALGORITHMS == ("ac", "hybrid-online", "hybrid", "ppo")
    assert tuple(AGENT_CLASSES) == agents.ALGORITHMS
    assert all(cls.config_class.algo == algo for algo, cls in AGENT_CLASSES.items())
    assert inspect.signature(run_validation).parameters["algos"].default == agents.ALGORITHMS

    def option(command, flag):
        sub = next(a for a in build_parser(command)._actions if a.dest == "command").choices[command]
        return next(a for a in sub._actions if flag in a.option_strings)

    assert tuple(option("quickstart", "--algo").choices) == agents.ALGORITHMS
    assert option("validate", "--algos").default == ",".join(agents.ALGORITHMS)
    assert ", ".join(agents.ALGORITHMS) in option("train", "--algo").help


def test_unknown_algorithm():
    with pytest.raises(ConfigError, match="unknown algorithm 'sac'"):
        make_config("sac")


def test_unknown_key_names_the_key():
    with pytest.raises(ConfigError, match="unknown config key 'learning_rate'"):
        make_config("ppo", {"learning_rate": 1e-3})
    with pytest.raises(ConfigError, match="'clip_eps'"):  # hybrid-online only knows it, ac does not
        make_config("ac", {"clip_eps": 0.1})


@pytest.mark.parametrize("key,value", [("lr", "fast"), ("n_epochs", 2.5), ("gamma", 1.5), ("clip_eps", 0.0),
                                       ("critic", "z"), ("multiplier", "adv"), ("hidden_sizes", [64, -1]),
                                       ("normalize_obs", "yes"), ("batch_size", 10**6), ("exploration", "ou"),
                                       ("obs_norm_min_std", -0.1), ("obs_norm_min_std", float("nan"))])
def test_bad_values_name_the_key(key, value):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        make_config("hybrid", {key: value})


def test_overrides_parse_as_toml():
    o = parse_overrides(["lr=0.01", "norm_adv=false", "hidden_sizes=[32, 32]", "critic=q", 'exploration="gsde"'])
    cfg = make_config("ppo", {k: v for k, v in o.items() if k != "critic"})
    assert cfg.lr == 0.01 and cfg.norm_adv is False and cfg.hidden_sizes == (32, 32) and cfg.exploration == "gsde"
    assert o["critic"] == "q"
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["lr"])


def test_toml_file_and_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('lr = 0.002\nn_steps = 64\ncritic = "q"\n')
    cfg, source = resolve_config("hybrid", "CartPole-v1", f, {"n_steps": 32})
    assert isinstance(cfg, HybridConfig) and cfg.lr == 0.002 and cfg.n_steps == 32 and cfg.critic == "q"
    assert str(f) in source
    f.write_text("lrr = 1\n")
    with pytest.raises(ConfigError, match="'lrr'"):
        resolve_config("hybrid", "CartPole-v1", f)
    f.write_text("lr = = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(f)


def test_presets_are_picked_by_env_id_and_are_valid():
    assert preset_path("hybrid", "CartPole-v1") is not None
    assert preset_path("hybrid", "MountainCarContinuous-v0") is not None
    cfg, source = resolve_config("hybrid", "MountainCarContinuous-v0")
    assert "preset" in source and cfg.exploration == "gsde"
    # module-qualified ids find the same preset file name
    assert preset_path("hybrid", "gymnasium:CartPole-v1") == preset_path("hybrid", "CartPole-v1")
    cfg, source = resolve_config("ppo", "Acrobot-v1")
    assert source == "defaults" and isinstance(cfg, PPOConfig)
    from agents.config import PRESET_DIR
    for p in PRESET_DIR.glob("*.toml"):
        algo = next(a for a in ("hybrid-online", "hybrid", "ppo", "ac") if p.name.startswith(a + "-"))
        make_config(algo, load_toml(p))


def test_ac_config_fields_are_documented():
    import dataclasses
    for f in dataclasses.fields(ACConfig):
        assert f.metadata.get("doc"), f.name


def test_obs_norm_min_std_keeps_a_sparse_readings_magnitude():
    """A reading that is 0 in 999 of 1000 observations has a running std of about 0.01: divided by it,
    0.2 and 0.6 both land on the clip. With ``obs_norm_min_std`` they stay apart; it is saved with the
    statistics, and a normaliser without it keeps its old state (so no preset fingerprint moves)."""
    import gymnasium as gym
    import numpy as np

    from agents.algorithms import make_agent
    from agents.normalize import ObsNormalizer

    data = np.zeros((1000, 2), np.float32)
    data[:, 0] = np.linspace(0.0, 1.0, 1000)  # a dense reading: std about 0.29, above the floor
    data[0, 1] = 0.3
    plain, floored = ObsNormalizer((2,)), ObsNormalizer((2,), min_std=0.05)
    for norm in (plain, floored):
        norm.update(data)
    probe = np.array([[0.5, 0.2], [0.5, 0.6]], np.float32)
    assert plain(probe)[:, 1].tolist() == [10.0, 10.0]
    out = floored(probe)
    assert out[0, 1] == pytest.approx(0.2 / 0.05, rel=0.02) and out[1, 1] == 10.0  # 12, clipped
    assert out[:, 0] == pytest.approx(plain(probe)[:, 0])  # a dense reading is normalised as before
    assert "min_std" not in plain.state_dict()
    again = ObsNormalizer((2,))
    again.load_state_dict(floored.state_dict())
    assert again.min_std == 0.05 and np.array_equal(again(probe), out)
    again.load_state_dict(plain.state_dict())  # a state from before the key
    assert again.min_std == 0.0
    spaces = gym.spaces.Box(-1.0, 1.0, (2,), np.float32), gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert make_agent("hybrid", make_config("hybrid", {"obs_norm_min_std": 0.05}), *spaces).obs_norm.min_std == 0.05
