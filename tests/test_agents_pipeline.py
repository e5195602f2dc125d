"""Collecting while learning (agents/pipeline.py): the one-rollout policy lag, reproducibility
in another process, learning, errors. (The batched env under the sequential trainer:
tests/test_learning_batched.py.)"""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents.algorithms import make_agent
from agents.config import make_config
from agents.pipeline import OverlappedCollector, make_collector
from agents.rollout import VectorEnvCollector

ROOT = Path(__file__).resolve().parents[1]
OVERLAPPED = {"collection": "overlapped"}


def _actor_bytes(checkpoint) -> bytes:
    actor = agents.load_checkpoint(checkpoint)["agent"]["actor"]
    return b"".join(actor[k].numpy().tobytes() for k in sorted(actor))


def _logp_under(agent, rollout) -> np.ndarray:
    with torch.no_grad():
        obs = torch.from_numpy(rollout.extras["obs_n"])
        return agent.actor.dist(obs).log_prob(torch.from_numpy(rollout.actions)).numpy()


def test_each_rollout_is_collected_by_the_policy_one_update_behind():
    cfg = make_config("hybrid", {"num_envs": 2, "n_steps": 16, "batch_size": 32, **OVERLAPPED})
    collector = OverlappedCollector("Pendulum-v1", None, cfg, "hybrid", seed=0)
    try:
        agent = make_agent("hybrid", cfg, collector.observation_space, collector.action_space)
        collector.attach(agent)
        policies = []  # the learner's actor at each collect call, as theta_0, theta_1, ...
        rollouts = []
        for k in range(4):
            policies.append(make_agent("hybrid", cfg, collector.observation_space, collector.action_space))
            policies[-1].actor.load_state_dict(agent.actor.state_dict())
            rollouts.append(collector.collect(None, 16))
            with torch.no_grad():  # "learn": move the learner's actor
                for p in agent.actor.parameters():
                    p.add_(0.05 * (k + 1))
        behaviour = [0, 0, 1, 2]  # R_0 and R_1 by theta_0, then R_k by theta_{k-1}
        for k, rollout in enumerate(rollouts):
            np.testing.assert_allclose(rollout.extras["logp"], _logp_under(policies[behaviour[k]], rollout), rtol=1e-5, atol=1e-5)
            if behaviour[k] != k:  # the learner's own policy at that time is another one
                assert not np.allclose(rollout.extras["logp"], _logp_under(policies[k], rollout), atol=1e-3)
        # the learner gets the collector's observation statistics with every rollout
        assert agent.obs_norm.rms.count == pytest.approx(1e-4 + 4 * 2 * 16)
        assert collector.describe()["collection"] == "overlapped"
    finally:
        collector.close()
    assert not collector._process.is_alive()


def test_overlapped_run_is_reproducible_in_another_process(tmp_path):
    def here(name, seed):
        return agents.train("CartPole-v1", "hybrid", seed=seed, steps=2048, out_dir=tmp_path / name, progress=False,
                            tensorboard=False, overrides=OVERLAPPED)

    a, b, c = here("a", 5), here("b", 5), here("c", 6)
    code = ("import agents; agents.train('CartPole-v1', 'hybrid', seed=5, steps=2048, out_dir=%r, progress=False, "
            "tensorboard=False, overrides={'collection': 'overlapped'})" % str(tmp_path / "other"))
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=300, capture_output=True)
    assert a.episode_returns and a.episode_returns == b.episode_returns
    assert _actor_bytes(a.checkpoint) == _actor_bytes(b.checkpoint) == _actor_bytes(tmp_path / "other" / "checkpoint.pt")
    assert _actor_bytes(c.checkpoint) != _actor_bytes(a.checkpoint)
    sequential = agents.train("CartPole-v1", "hybrid", seed=5, steps=2048, progress=False, tensorboard=False,
                              out_dir=tmp_path / "seq")
    assert _actor_bytes(sequential.checkpoint) != _actor_bytes(a.checkpoint)  # another run: the lag changes it
    assert agents.load_checkpoint(a.checkpoint)["collector"]["collection"] == "overlapped"


@pytest.mark.slow
def test_overlapped_hybrid_learns_cartpole():
    """The CartPole preset's small rollouts and KL early stop pay for the lag (the first
    update's ratio already holds one update's KL): at 30k steps it is half-way where the
    sequential run solves it; learning is what is checked (the driving preset: test_learning_to_drive)."""
    policies = {}

    def capture(state):
        policies.setdefault("first", state.policy())
        policies["last"] = state.policy()

    agents.train("CartPole-v1", "hybrid", seed=0, steps=30_000, progress=False, tensorboard=False, overrides=OVERLAPPED,
                 callback=capture, callback_every=1)
    first, last = (agents.evaluate(policies[k], episodes=50, seed=123).mean() for k in ("first", "last"))
    assert last >= 100 and last >= 4 * first, (first, last)


def test_collector_process_errors_reach_the_learner():
    cfg = make_config("hybrid", {"num_envs": 2, "n_steps": 16, "batch_size": 32, **OVERLAPPED})
    with pytest.raises(TypeError, match="no_such_option"):
        OverlappedCollector("CartPole-v1", {"no_such_option": 1}, cfg, "hybrid", seed=0)
    with pytest.raises(agents.ConfigError, match="NoSuchEnv"):
        agents.train("NoSuchEnv-v0", "hybrid", steps=64, progress=False, tensorboard=False, overrides=OVERLAPPED)


def test_a_given_collector_factory_collects_sequentially_with_a_warning():
    cfg = make_config("hybrid", {"num_envs": 2, **OVERLAPPED})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        collector = make_collector("CartPole-v1", None, cfg, "hybrid", 0, custom=VectorEnvCollector)
    collector.close()
    assert type(collector) is VectorEnvCollector
    assert any("overlapped" in str(w.message) for w in caught)
