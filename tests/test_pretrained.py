"""The shipped pretrained hybrid driver."""

import gymnasium as gym
import pytest

import agents
from drivesim.evaluation import lap_trial
from drivesim_cli import main
from drivesim_cli.checkpoints import resolve_checkpoint

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name, max_bytes", [("pretrained", 1_000_000), ("pretrained-plain", 300_000)])
def test_shipped_drivers_load_and_lap_the_oval_cleanly(name, max_bytes):
    """Both shipped drivers, each with the readings it was trained with, lap the oval without a contact."""
    from drivesim import observation_settings

    path = resolve_checkpoint(name)
    assert path.stat().st_size < max_bytes  # the limit for the shipped driver (1 MB); the plain one is smaller
    policy = agents.load_policy(path)
    assert policy.algo == "hybrid" and policy.env_id == "drivesim/RandomTrack-v0"
    env = gym.make("drivesim/Track-v0", track="oval", **observation_settings(policy.env_kwargs))
    trial = lap_trial(env, policy, seed=0)
    env.close()
    assert trial.completed and trial.collisions == 0
    assert trial.lap_time < 1.3 * 38.2  # the reference driver's oval lap, bench/RESULTS.md


def test_the_robust_drivers_old_name_still_names_it():
    from drivesim_cli.checkpoints import shipped_name

    assert resolve_checkpoint("pretrained-robust") == resolve_checkpoint("pretrained")
    assert resolve_checkpoint("pretrained-plain") != resolve_checkpoint("pretrained")
    assert shipped_name("pretrained-robust") == "pretrained" and shipped_name("runs/x/checkpoint.pt") is None


def test_pretrained_regression_suite_passes(capsys):
    # default suite for --checkpoint pretrained: scenarios/suites/pretrained.toml and its baseline
    assert main(["regress", "--checkpoint", "pretrained", "--workers", "2", "-q"]) == 0
    out = capsys.readouterr().out
    assert "suite 'pretrained', driver 'pretrained'" in out and "PASSED" in out


def test_robust_driver_laps_the_icy_oval_where_the_plain_driver_crashes():
    """``pretrained`` (the DAgger driver of the randomised world, 64 rays and the grip
    reading): on the oval at friction 0.3 it laps without a contact; ``pretrained-plain`` does not."""
    from drivesim import observation_settings

    outcomes = {}
    for name in ("pretrained", "pretrained-plain"):
        policy = agents.load_policy(resolve_checkpoint(name))
        env = gym.make("drivesim/Track-v0", track="oval", friction=0.3, max_steps=2500,
                       **observation_settings(policy.env_kwargs))
        trial = lap_trial(env, policy, seed=0)
        env.close()
        outcomes[name] = trial.completed and trial.collisions == 0
    assert outcomes == {"pretrained": True, "pretrained-plain": False}
