"""Checkpoints: round trip, resume, and clear errors for corrupt or mismatched files."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
from agents import CheckpointError
from agents import DeterministicPolicy


def _train(tmp_path, algo="hybrid", env="CartPole-v1", steps=2048, **kw):
    captured = {}

    def cb(state):
        captured["policy"] = state.policy()

    r = agents.train(env, algo, seed=1, steps=steps, out_dir=tmp_path, progress=False, tensorboard=False,
                     callback=cb, callback_every=10**9, **kw)
    return r, captured["policy"]


@pytest.mark.parametrize("algo,env,extra", [
    ("hybrid", "CartPole-v1", {}),
    ("ppo", "MountainCarContinuous-v0", {"overrides": {"exploration": "gsde", "normalize_reward": True}}),
    ("hybrid-online", "Pendulum-v1", {}),
])
def test_round_trip_gives_identical_actions(tmp_path, algo, env, extra):
    r, live = _train(tmp_path, algo, env, steps=1024 if algo != "hybrid-online" else 300, **extra)
    loaded = agents.load_policy(r.checkpoint)
    assert loaded.env_id == env and loaded.algo == algo
    assert loaded.observation_space == live.observation_space and loaded.action_space == live.action_space
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, live.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(loaded.batch(obs), live.batch(obs))
    a = loaded(obs[0])
    assert loaded.action_space.contains(a if loaded.discrete else np.asarray(a, np.float32))
    # loading a run directory works too
    np.testing.assert_array_equal(agents.load_policy(tmp_path).batch(obs), live.batch(obs))


def test_checkpoint_holds_everything_needed_and_loads_without_pickle(tmp_path):
    r, _ = _train(tmp_path)
    ckpt = torch.load(r.checkpoint, weights_only=True)
    for key in ("algo", "env_id", "env_kwargs", "config", "observation_space", "action_space", "agent", "counters"):
        assert key in ckpt
    assert {"actor", "critic", "optimizer", "obs_norm"} <= set(ckpt["agent"])
    assert ckpt["counters"]["steps"] == r.steps


def test_resume_continues_the_run(tmp_path):
    r1, _ = _train(tmp_path, steps=2048)
    r2 = agents.resume(tmp_path, steps=1024, progress=False, tensorboard=False)
    assert r2.steps == r1.steps + 1024
    ckpt = agents.load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["counters"]["steps"] == r2.steps
    lines = (tmp_path / "episodes.csv").read_text().splitlines()
    assert lines[0].startswith("episode") and len(lines) == 1 + r2.episodes  # appended, one header


def test_a_resumed_run_continues_its_budget_schedule_and_counters(tmp_path):
    fresh = agents.Budget.for_run(steps=1000, episodes=None, state=agents.RunState())
    assert (fresh.target, fresh.progress_remaining(agents.RunState(steps=250))) == (1000, 0.75)
    r1, _ = _train(tmp_path, steps=2048)
    state = agents.RunState.from_checkpoint(agents.load_checkpoint(tmp_path))
    assert (state.seed, state.steps, state.episodes) == (1, r1.steps, r1.episodes) and state.updates > 0
    more = agents.Budget.for_run(steps=2048, episodes=None, state=state)
    assert more.target == 4096 and more.progress_remaining(state) == 0.5  # the schedules go on, they do not restart
    assert state.run_seed() != state.seed  # a resumed run does not replay the random streams of its start
    with pytest.raises(agents.ConfigError, match="exactly one budget"):
        agents.Budget.for_run(steps=10, episodes=10, state=state)


def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    r, _ = _train(tmp_path)
    data = r.checkpoint.read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        agents.load_policy(bad)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt"):
        agents.load_policy(garbage)
    with pytest.raises(CheckpointError, match="not found"):
        agents.load_policy(tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a drivesim"):
        agents.load_policy(other)


class Evil:
    def __reduce__(self):
        return (print, ("executed!",))


def test_loading_never_executes_code(tmp_path, capsys):
    path = tmp_path / "evil.pt"
    torch.save({"format": "drivesim-agents-checkpoint", "payload": Evil()}, path)
    with pytest.raises(CheckpointError):
        agents.load_policy(path)
    assert "executed!" not in capsys.readouterr().out


def test_mismatched_env_is_a_clear_error(tmp_path):
    r, _ = _train(tmp_path)
    policy = agents.load_policy(r.checkpoint)
    with pytest.raises(CheckpointError, match="observation space .* does not match"):
        agents.evaluate(policy, episodes=1, env_id="MountainCarContinuous-v0")
    # a policy claiming 3 actions against CartPole's 2
    three = DeterministicPolicy(policy.actor, policy.obs_norm, policy.observation_space, gym.spaces.Discrete(3), policy.env_id, policy.env_kwargs)
    with pytest.raises(CheckpointError, match="action space .* does not match"):
        agents.evaluate(three, episodes=1)


def test_resume_refuses_a_checkpoint_edited_to_another_env(tmp_path):
    r, _ = _train(tmp_path)
    ckpt = torch.load(r.checkpoint, weights_only=True)
    ckpt["env_id"] = "Acrobot-v1"  # 6 observations, 3 actions
    torch.save(ckpt, r.checkpoint)
    with pytest.raises(CheckpointError, match="does not match"):
        agents.resume(tmp_path, steps=256, progress=False, tensorboard=False)


def test_atomic_write_leaves_no_temp_files(tmp_path):
    _train(tmp_path)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
