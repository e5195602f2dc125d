"""bench/robust_driver.py, the robust driver's yardstick, on a tiny case: every driver on the
same plain and randomised test tracks, with the targets and the breakdown by condition."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_robust_driver_bench_judges_every_driver_on_the_same_tracks(tmp_path):
    out = tmp_path / "robust.json"
    cmd = [sys.executable, str(ROOT / "bench" / "robust_driver.py"), "--checkpoint", "pretrained", "--tracks", "2",
           "--workers", "1", "--train-sb3", "1024", "--sb3-out", str(tmp_path / "sb3"), "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "| tyre grip (x dry asphalt) |" in done.stdout and "## Targets" in done.stdout
    report = json.loads(out.read_text())
    assert (tmp_path / "sb3" / "model.zip").is_file() and (tmp_path / "sb3" / "vecnormalize.pkl").is_file()
    for world, randomize in (("plain", "none"), ("randomized", "full")):
        r = report[world]
        assert r["randomize"] == randomize and set(r["drivers"]) == {"hybrid", "sb3-ppo"}
        tracks = {name: [t["track"] for t in trials] for name, trials in r["per_track"].items()}
        assert all(t == ["random:2000000", "random:2000001"] for t in tracks.values())
        conditions = [[t["conditions"] for t in trials] for trials in r["per_track"].values()]
        assert all(c == conditions[0] for c in conditions)  # the same draws for every driver
        assert r["reference"]["completion"] == 1.0
        assert sum(row["episodes"] for row in r["breakdown"]["hybrid"] if row["condition"] == "friction") == 2
    assert report["plain"]["drivers"]["hybrid"]["completion"] == 1.0  # the pretrained driver laps plain tracks
    assert {t["target"]: t["met"] for t in report["targets"]}["plain: hybrid 100% clean laps"] is True


def test_robust_driver_bench_judges_switchback_and_validation_tracks_and_refuses_the_wrong_readings(tmp_path):
    out = tmp_path / "robust.json"
    cmd = [sys.executable, str(ROOT / "bench" / "robust_driver.py"), "--checkpoint", "pretrained", "--tracks", "1",
           "--workers", "1", "--generator", "switchback", "--track-set", "validation", "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert report["tracks"] == ["switchback:1000000", "switchback:1000000"]
    assert [t["track"] for t in report["plain"]["per_track"]["reference"]] == ["switchback:1000000"]
    # the same observation shape, other readings: refused by name rather than driven blind
    done = subprocess.run(cmd[:-2] + ["--env-kwargs", '{"ray_layout": "forward"}'], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode != 0 and "trained with ray_layout='uniform', but the env has ray_layout='forward'" in done.stderr


def test_an_ensemble_of_checkpoints_drives_their_mean_action_and_refuses_a_member_that_does_not_fit(monkeypatch):
    import numpy as np
    import pytest

    import agents
    import drivesim  # noqa: F401  (registers the envs)
    import gymnasium as gym
    from drivesim_cli import CLIError

    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import robust_driver

    class Fixed:  # a member whose action is always ``action``
        def __init__(self, action):
            self.action = np.array([action])

        def batch(self, obs):
            return np.repeat(self.action, len(obs), axis=0)

    mean = agents.MeanPolicy([Fixed([1.0, -1.0]), Fixed([0.0, 0.5])])
    assert np.allclose(mean(np.zeros(3)), [0.5, -0.25]) and np.allclose(mean.batch(np.zeros((2, 3))), [[0.5, -0.25]] * 2)
    env = gym.make("drivesim/Track-v0")
    try:
        obs, _ = env.reset(seed=0)
        single = robust_driver.CheckpointDriver("pretrained")(env)
        twice = robust_driver.CheckpointDriver("pretrained, pretrained")(env)
        assert isinstance(twice, agents.MeanPolicy) and len(twice.members) == 2
        assert np.allclose(twice(obs), single(obs), atol=1e-6)
        with pytest.raises(agents.CheckpointError):  # pretrained-robust reads more than this env gives
            robust_driver.CheckpointDriver("pretrained,pretrained-robust")(env)
    finally:
        env.close()
    with pytest.raises(CLIError, match="empty checkpoint"):
        robust_driver.CheckpointDriver("pretrained,").paths()
