"""issue 9: config files and actions that are not what they should be are clear errors."""

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim_cli import main


@pytest.mark.parametrize("make, message", [
    (lambda p: (p.write_bytes("lr = 0.001 # caf\xe9\n".encode("latin-1")), p)[1], "not UTF-8"),
    (lambda p: (p.mkdir(), p)[1], "is a directory"),
])
def test_a_config_that_is_not_utf8_text_or_is_a_directory_is_a_clean_error(tmp_path, capsys, make, message):
    config = make(tmp_path / "cfg.toml")
    code = main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "64", "--out", str(tmp_path / "r"),
                 "--config", str(config), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "cfg.toml" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_a_suite_file_that_is_not_utf8_is_a_clean_error(tmp_path, capsys):
    suite = tmp_path / "suite.toml"
    suite.write_bytes('name = "caf\xe9"\nscenarios = ["lap-oval"]\n'.encode("latin-1"))
    assert main(["regress", "--suite", str(suite), "-q"]) == 2
    assert "suite.toml" in capsys.readouterr().err


@pytest.mark.parametrize("action, problem", [
    ({0: 0.1, 1: 0.5}, "not objects"),
    ({"steering": 0.1, "throttle": 0.5}, "not objects"),
    (np.array([0.1 + 1j, 0.5]), "not complex numbers"),
    ([0.1 + 0j, 0.5], "not complex numbers"),
    (["0.1", "0.5"], "not strings"),
    ([0.1, [0.5, 0.2]], "2 real numbers"),
    ([0.1, 0.5, 0.0], "not 3"),
    (None, "not objects"),
    ([float("nan"), 0.0], "finite"),
])
def test_an_action_that_is_not_two_real_numbers_is_a_clear_error(action, problem):
    env = gym.make("drivesim/Track-v0")
    env.reset(seed=0)
    with pytest.raises(drivesim.ActionError, match="drivesim: action must be") as err:
        env.unwrapped.step(action)
    assert problem in str(err.value)
    # the env is still usable with a good action, given as an array, a list or a tuple
    for good in (np.array([0.1, 0.5], np.float32), [0.1, 0.5], (0, 1)):
        assert env.unwrapped.step(good)[0].shape == env.observation_space.shape
