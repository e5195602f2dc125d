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
    plain = [("pretrained-plain" if arg == "pretrained" else arg) for arg in cmd[:-2]]
    done = subprocess.run(plain + ["--env-kwargs", '{"ray_layout": "forward"}'], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 2 and "trained with ray_layout='uniform', but the env has ray_layout='forward'" in done.stderr
    # without the readings it was trained with (the default settings for the robust driver): an error, not a traceback
    done = subprocess.run(cmd[:-2] + ["--env-kwargs", "{}"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 2 and "does not match env" in done.stderr and "Traceback" not in done.stderr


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
    lone = Fixed([0.25, 0.75])
    assert agents.MeanPolicy.of([lone]) is lone  # a lone member drives as itself
    with pytest.raises(ValueError, match="no members"):
        agents.MeanPolicy.of([])
    env = gym.make("drivesim/Track-v0")
    try:
        obs, _ = env.reset(seed=0)
        single = robust_driver.CheckpointDriver("pretrained-plain")(env)
        twice = robust_driver.CheckpointDriver("pretrained-plain, pretrained-plain")(env)
        assert isinstance(twice, agents.MeanPolicy) and len(twice.members) == 2
        assert np.allclose(twice(obs), single(obs), atol=1e-6)
        with pytest.raises(agents.CheckpointError):  # pretrained (the robust driver) reads more than this env gives
            robust_driver.CheckpointDriver("pretrained-plain,pretrained")(env)
    finally:
        env.close()
    with pytest.raises(CLIError, match="empty checkpoint"):
        robust_driver.CheckpointDriver("pretrained-plain,").paths()


def test_stability_bench_judges_every_round_of_a_dagger_run_and_finds_the_worst_drop_after_the_target(tmp_path):
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import robust_stability
    finally:
        sys.path.remove(str(ROOT / "bench"))
    # the target's rule on a curve: from its first round at the target on, the worst evaluation's fall below it
    assert robust_stability.stability([0.5, 0.92, 0.85, 0.95], 0.9) == {
        "first_at_target": 1, "worst_after": 0.85, "drop_below_target": 0.9 - 0.85}
    assert robust_stability.stability([0.5, 0.92, 0.95], 0.9)["drop_below_target"] == 0.0
    assert robust_stability.stability([0.5, 0.6], 0.9)["first_at_target"] is None

    from cli_run import TINY
    from drivesim_cli import main

    run = tmp_path / "dagger"
    assert main(["train", "--env", "drivesim/RandomTrack-v0", "--algo", "hybrid", "--steps", "64", "--imitate", "512",
                 "--imitate-rounds", "2", "--imitate-keep-rounds", "--out", str(run), *TINY]) == 0
    out = tmp_path / "stability.json"
    cmd = [sys.executable, str(ROOT / "bench" / "robust_stability.py"), "--runs", str(run), "--tracks", "1",
           "--workers", "1", "--env-kwargs", '{"max_steps": 300}', "--json", str(out), "--plot", str(tmp_path / "s.png")]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    r = report["runs"][str(run)]
    assert r["rounds"] == [1, 2] and r["labelled_steps"] == [256, 512] and len(r["completion"]) == 2
    assert report["tracks"] == ["random:1000000", "random:1000000"]  # validation tracks by default
    assert (tmp_path / "s.png").stat().st_size > 0 and "| first at 90% |" in done.stdout
    # a directory without round checkpoints is refused by name, before any lap
    done = subprocess.run(cmd[:3] + [str(tmp_path)] + cmd[4:], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode != 0 and "no imitation-round<k>.pt" in done.stderr
