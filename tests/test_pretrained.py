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


def test_robust_driver_laps_the_icy_oval_where_the_plain_driver_crashes():
    """``pretrained-robust`` (the DAgger driver of the randomised world, 64 rays and the grip
    reading): on the oval at friction 0.3 it laps without a contact; ``pretrained`` does not."""
    from drivesim import observation_settings

    path = resolve_checkpoint("pretrained-robust")
    assert path.stat().st_size < 1_000_000  # the limit for a shipped driver
    outcomes = {}
    for name in ("pretrained-robust", "pretrained"):
        policy = agents.load_policy(resolve_checkpoint(name))
        env = gym.make("drivesim/Track-v0", track="oval", friction=0.3, max_steps=2500,
                       **observation_settings(policy.env_kwargs))
        trial = lap_trial(env, policy, seed=0)
        env.close()
        outcomes[name] = trial.completed and trial.collisions == 0
    assert outcomes == {"pretrained-robust": True, "pretrained": False}
