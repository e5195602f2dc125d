"""`drivesim train / eval / resume`: a round trip and clean errors for bad input."""

import json

import pytest

from drivesim_cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_train_eval_resume_round_trip(tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, _ = run(capsys, "train", "--env", "CartPole-v1", "--algo", "hybrid", "--seed", "0", "--steps", "2048",
                          "--out", str(out), "--no-progress", "--no-tensorboard", "--set", "n_epochs=4")
    assert code == 0 and (out / "checkpoint.pt").is_file() and "trained 2048 steps" in stdout
    code, stdout, _ = run(capsys, "eval", "--checkpoint", str(out / "checkpoint.pt"), "--episodes", "5", "--json", str(tmp_path / "e.json"))
    assert code == 0 and "mean return" in stdout
    data = json.loads((tmp_path / "e.json").read_text())
    assert len(data["returns"]) == 5 and data["mean"] == pytest.approx(sum(data["returns"]) / 5)
    code, stdout, _ = run(capsys, "resume", "--out", str(out), "--steps", "512", "--no-progress", "--no-tensorboard")
    assert code == 0 and "trained 2560 steps" in stdout


def test_show_config_uses_the_preset(capsys):
    code, stdout, _ = run(capsys, "train", "--env", "MountainCarContinuous-v0", "--algo", "hybrid", "--episodes", "200",
                          "--out", "unused", "--show-config")
    assert code == 0 and "preset hybrid-MountainCarContinuous-v0.toml" in stdout and "exploration = 'gsde'" in stdout


@pytest.mark.parametrize("argv,message", [
    (["train", "--env", "CartPole-v1", "--algo", "sac", "--steps", "10"], "unknown algorithm 'sac'"),
    (["train", "--env", "NoSuchEnv-v9", "--algo", "ppo", "--steps", "10"], "unknown env 'NoSuchEnv-v9'"),
    (["train", "--env", "nosuchmodule:Foo-v0", "--algo", "ppo", "--steps", "10"], "unknown env"),
    (["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "10", "--set", "lrr=1"], "unknown config key 'lrr'"),
    (["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "10", "--set", "gamma=2"], "'gamma'"),
    (["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "0"], "positive"),
    (["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "10", "--env-kwargs", "{bad"], "--env-kwargs"),
])
def test_bad_input_is_a_clean_error(tmp_path, capsys, argv, message):
    code, _, err = run(capsys, *argv, "--out", str(tmp_path / "x"), "--no-progress")
    assert code == 2 and message in err and "Traceback" not in err


def test_bad_checkpoint_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    code, _, err = run(capsys, "eval", "--checkpoint", str(bad), "--episodes", "1")
    assert code == 2 and "corrupt" in err
    code, _, err = run(capsys, "resume", "--out", str(tmp_path), "--steps", "10")
    assert code == 2 and "no checkpoint" in err
    out = tmp_path / "run"
    assert main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "256", "--out", str(out), "--no-progress",
                 "--no-tensorboard", "--set", "n_steps=32"]) == 0
    code, _, err = run(capsys, "eval", "--checkpoint", str(out), "--episodes", "1", "--env", "Pendulum-v1")
    assert code == 2 and "does not match" in err


def test_eval_and_regress_refuse_a_checkpoint_made_for_other_spaces(tmp_path, capsys):
    import gymnasium as gym

    import drivesim  # noqa: F401  (registers the ids)
    from drivesim_cli.regress import _checkpoint_policy

    out = tmp_path / "run"
    assert main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "256", "--out", str(out), "--no-progress",
                 "--no-tensorboard", "--set", "n_steps=32"]) == 0
    code, _, err = run(capsys, "eval", "--checkpoint", str(out), "--episodes", "1", "--env", "drivesim/Track-v0")
    assert code == 2 and "observation space Box(shape=(4,)) does not match env 'drivesim/Track-v0'" in err
    from scenarios.drivers import NotApplicable

    env = gym.make("drivesim/Track-v0")
    # in regress, a scenario of other spaces is not applicable to the checkpoint (skipped, issue 9)
    with pytest.raises(NotApplicable, match="does not match env 'drivesim/Track-v0'.*trained on 'CartPole-v1'"):
        _checkpoint_policy((str(out / "checkpoint.pt"),), env)
    env.close()
