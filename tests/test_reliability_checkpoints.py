"""issue 9: checkpoints run no code and bad ones are clear errors; `render` replaces a video
only with a complete one; eval/render refuse bad seeds and output paths up front."""

import json
import subprocess
import sys

import pytest
import torch

from cli_run import TINY, run
from drivesim_cli import main


@pytest.fixture(scope="module")
def cartpole(tmp_path_factory):
    out = tmp_path_factory.mktemp("cp") / "run"
    assert main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "64", "--out", str(out), *TINY]) == 0
    return out / "checkpoint.pt"


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    out = tmp_path_factory.mktemp("drive") / "run"
    assert main(["train", "--env", "drivesim/Track-v0", "--algo", "ppo", "--steps", "64", "--out", str(out), *TINY]) == 0
    return out / "checkpoint.pt"


def edited(checkpoint, tmp_path, name="edited.pt", **changes):
    ckpt = torch.load(checkpoint, weights_only=True)
    for key, value in changes.items():
        if key == "nan_weights":
            for tensor in ckpt["agent"]["actor"].values():
                tensor.fill_(float("nan"))
        else:
            ckpt[key] = value
    path = tmp_path / name
    torch.save(ckpt, path)
    return path


def test_a_checkpoint_env_id_never_imports_the_module_it_names(cartpole, tmp_path):
    """`this:Foo-v0` would print the Zen of Python if the module were imported."""
    bad = edited(cartpole, tmp_path, env_id="this:Foo-v0")
    for argv in (["eval", "--checkpoint", str(bad), "--episodes", "1"],
                 ["render", "--checkpoint", str(bad), "--out", str(tmp_path / "x.mp4"), "--no-progress"]):
        proc = subprocess.run([sys.executable, "-m", "drivesim_cli", *argv], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert "Beautiful is better than ugly" not in proc.stdout + proc.stderr
        assert "does not import modules named in a checkpoint" in proc.stderr and "--env" in proc.stderr


def test_a_foreign_module_prefix_of_a_registered_id_is_dropped(cartpole, tmp_path, capsys):
    ckpt = edited(cartpole, tmp_path, env_id="this:CartPole-v1")
    code, out, _ = run(capsys, "eval", "--checkpoint", str(ckpt), "--episodes", "2")
    assert code == 0 and out.startswith("CartPole-v1:") and "Beautiful" not in out


def test_resume_does_not_import_the_module_either(cartpole, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    edited(cartpole, run_dir, name="checkpoint.pt", env_id="this:Foo-v0")
    proc = subprocess.run([sys.executable, "-m", "drivesim_cli", "resume", "--out", str(run_dir), "--steps", "64",
                           "--no-progress"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Beautiful" not in proc.stdout + proc.stderr and "--env" in proc.stderr


@pytest.mark.parametrize("env_id", ["NoSuchEnv-v0", "nowhere/Track-v0"])
def test_an_unregistered_checkpoint_env_is_a_clean_error(cartpole, tmp_path, capsys, env_id):
    bad = edited(cartpole, tmp_path, env_id=env_id)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "checkpoint.pt").write_bytes(bad.read_bytes())
    for argv in (["eval", "--checkpoint", str(bad), "--episodes", "1"],
                 ["render", "--checkpoint", str(bad), "--out", str(tmp_path / "x.mp4"), "--no-progress"],
                 ["resume", "--out", str(run_dir), "--steps", "64", "--no-progress"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and "not a registered Gymnasium id" in err and "--env" in err, (argv, err)
    # --env chooses the env instead
    code, _, _ = run(capsys, "eval", "--checkpoint", str(bad), "--episodes", "1", "--env", "CartPole-v1")
    assert code == 0


def test_nan_weights_are_refused_by_eval_render_and_resume(cartpole, driver, tmp_path, capsys):
    for name, ckpt in (("cartpole", cartpole), ("driver", driver)):
        bad = edited(ckpt, tmp_path, name=f"{name}.pt", nan_weights=True)
        run_dir = tmp_path / name
        run_dir.mkdir()
        (run_dir / "checkpoint.pt").write_bytes(bad.read_bytes())
        for argv in (["eval", "--checkpoint", str(bad), "--episodes", "2"],
                     ["render", "--checkpoint", str(bad), "--out", str(tmp_path / "x.mp4"), "--no-progress"],
                     ["resume", "--out", str(run_dir), "--steps", "64", "--no-progress"]):
            code, _, err = run(capsys, *argv)
            assert code == 2 and "non-finite weights" in err and "Traceback" not in err, (argv, err)


def _nan_policy(monkeypatch):
    import agents

    real = agents.load_policy

    def load(path):
        policy = real(path)
        for p in policy.actor.parameters():
            p.data.fill_(float("nan"))
        return policy

    monkeypatch.setattr(agents, "load_policy", load)


def test_a_crashing_render_leaves_the_old_video_untouched(driver, tmp_path, capsys, monkeypatch):
    video = tmp_path / "lap.mp4"
    assert main(["render", "--out", str(video), "--max-steps", "5", "--no-progress"]) == 0
    before = video.read_bytes()
    _nan_policy(monkeypatch)  # the policy outputs NaN: the env refuses the first action
    code, _, err = run(capsys, "render", "--checkpoint", str(driver), "--out", str(video), "--no-progress")
    assert code == 2 and "finite" in err and "was not written" in err
    assert video.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lap.mp4"]  # no temporary file left beside it


def test_an_interrupted_render_leaves_the_old_video_untouched(tmp_path, monkeypatch):
    from drivesim import video as video_module

    path = tmp_path / "lap.mp4"
    assert main(["render", "--out", str(path), "--max-steps", "5", "--no-progress"]) == 0
    before = path.read_bytes()
    writes = []
    real = video_module.VideoWriter.write

    def write(self, frame):
        writes.append(1)
        if len(writes) == 10:
            raise KeyboardInterrupt
        real(self, frame)

    monkeypatch.setattr(video_module.VideoWriter, "write", write)
    assert main(["render", "--out", str(path), "--max-steps", "50", "--no-progress"]) == 130
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["lap.mp4"]


@pytest.mark.parametrize("argv, message", [
    (["eval", "--episodes", "1", "--seed", "-1"], "--seed"),
    (["render", "--seed", "-1"], "--seed"),
    (["eval", "--episodes", "1", "--json", "{tmp}"], "is a directory"),
    (["render", "--out", "/proc/x.mp4"], "cannot write"),
    (["eval", "--episodes", "1", "--env-kwargs", '{"num_rays": -1}'], "num_rays"),
])
def test_bad_eval_and_render_arguments_are_clean_errors(driver, tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, _, err = run(capsys, argv[0], "--checkpoint", str(driver), *argv[1:])
    assert code == 2 and message in err and "Traceback" not in err, err


def test_train_with_bad_env_kwargs_is_a_clean_error(tmp_path, capsys):
    code, _, err = run(capsys, "train", "--env", "drivesim/Track-v0", "--algo", "ppo", "--steps", "64",
                       "--out", str(tmp_path / "r"), "--env-kwargs", '{"num_rays": -1}', *TINY)
    assert code == 2 and "num_rays" in err and "Traceback" not in err
    code, _, err = run(capsys, "train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "64", "--seed", "-1",
                       "--out", str(tmp_path / "r"), *TINY)
    assert code == 2 and "--seed" in err


def test_eval_json_is_written_atomically_with_the_umask(cartpole, tmp_path, capsys):
    import os

    old = os.umask(0o022)
    try:
        assert main(["eval", "--checkpoint", str(cartpole), "--episodes", "2", "--json", str(tmp_path / "e.json")]) == 0
    finally:
        os.umask(old)
    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 2
    assert (tmp_path / "e.json").stat().st_mode & 0o777 == 0o644
