"""The shipped pretrained hybrid driver."""

import gymnasium as gym
import pytest

import agents
from drivesim.evaluation import lap_trial
from drivesim_cli import main
from drivesim_cli.checkpoints import resolve_checkpoint

pytestmark = pytest.mark.slow


def test_pretrained_driver_loads_and_laps_the_oval_cleanly():
    path = resolve_checkpoint("pretrained")
    assert path.stat().st_size < 300_000  # small enough to ship
    policy = agents.load_policy(path)
    assert policy.algo == "hybrid" and policy.env_id == "drivesim/RandomTrack-v0"
    env = gym.make("drivesim/Track-v0", track="oval")
    trial = lap_trial(env, policy, seed=0)
    env.close()
    assert trial.completed and trial.collisions == 0
    assert trial.lap_time < 1.3 * 38.2  # the reference driver's oval lap, bench/RESULTS.md


def test_pretrained_regression_suite_passes(capsys):
    # default suite for --checkpoint pretrained: scenarios/suites/pretrained.toml and its baseline
    assert main(["regress", "--checkpoint", "pretrained", "--workers", "2", "-q"]) == 0
    out = capsys.readouterr().out
    assert "suite 'pretrained', driver 'pretrained'" in out and "PASSED" in out
