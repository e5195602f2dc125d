"""Reproducibility and a small learning run."""

import numpy as np
import pytest
import torch

import agents


@pytest.mark.parametrize("algo,env,steps", [("hybrid", "CartPole-v1", 3000), ("ac", "CartPole-v1", 400),
                                            ("ppo", "MountainCarContinuous-v0", 2048), ("hybrid-online", "Pendulum-v1", 400)])
def test_same_seed_same_run(tmp_path, algo, env, steps):
    overrides = {"exploration": "gsde", "num_envs": 2, "n_steps": 256, "batch_size": 64} if env.startswith("Mountain") else None

    def run(name, seed):
        r = agents.train(env, algo, seed=seed, steps=steps, out_dir=tmp_path / name, progress=False, tensorboard=False,
                         overrides=overrides)
        return r, agents.load_checkpoint(r.checkpoint)["agent"]["actor"]

    (a, actor_a), (b, actor_b), (other, actor_other) = run("a", 7), run("b", 7), run("other", 8)
    assert a.episode_returns, "every budget finishes episodes, so that the returns are compared"
    assert a.episode_returns == b.episode_returns
    assert all(torch.equal(actor_a[k], actor_b[k]) for k in actor_a)
    assert other.episode_returns != a.episode_returns
    assert any(not torch.equal(actor_a[k], actor_other[k]) for k in actor_a)


@pytest.mark.slow
def test_hybrid_learns_cartpole_within_a_small_budget():
    captured = {}
    # 40k steps: the preset solves CartPole in a median 30,720 (bench/RESULTS.md), and a 30k budget,
    # at the edge, passed or failed (113) with the CPU's rounding; 40k reaches 500 with the pinned kernels
    r = agents.train("CartPole-v1", "hybrid", seed=0, steps=40_000, progress=False, tensorboard=False,
                     callback=lambda s: captured.setdefault("p", s.policy()) and None, callback_every=10**9)
    returns = agents.evaluate(captured["p"], episodes=100, seed=123)
    assert returns.mean() >= 195, returns.mean()


def test_episode_budget_counts_episodes_and_truncation_is_recorded():
    r = agents.train("CartPole-v1", "ppo", seed=0, episodes=25, progress=False, tensorboard=False,
                     overrides={"num_envs": 4, "n_steps": 64, "batch_size": 64})
    assert r.episodes >= 25 and len(r.episode_returns) == 25
    assert all(x == int(x) and 8 <= x <= 500 for x in r.episode_returns)
    r = agents.train("CartPole-v1", "ac", seed=0, episodes=3, progress=False, tensorboard=False,
                     env_kwargs={"max_episode_steps": 20})
    assert len(r.episode_returns) == 3 and all(x <= 20 for x in r.episode_returns)


def test_training_writes_logs(tmp_path):
    agents.train("CartPole-v1", "hybrid", seed=0, steps=4096, out_dir=tmp_path, progress=False, tensorboard=True,
                 overrides={"log_interval": 512})
    import csv
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert rows and {"approx_kl", "clipfrac", "explained_variance", "sps", "policy_loss", "value_loss"} <= set(rows[0])
    assert float(rows[-1]["sps"]) > 0 and rows[-1]["approx_kl"] != ""
    eps = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    assert len(eps) > 10 and float(eps[0]["return"]) > 0
    assert any((tmp_path / "tb").iterdir())
    assert (tmp_path / "config.toml").read_text().count("=") > 10
    # the written config.toml is itself a valid --config
    cfg, _ = agents.resolve_config("hybrid", "CartPole-v1", tmp_path / "config.toml")
    assert cfg.n_steps == 32


@pytest.mark.parametrize("env", ["CartPole-v1", "Pendulum-v1"])
@pytest.mark.parametrize("algo,overrides", [
    ("hybrid", {"critic": "q", "multiplier": "q"}),
    ("hybrid", {"critic": "q", "multiplier": "q-v"}),
    ("hybrid", {"critic": "v", "multiplier": "q-v"}),
    ("hybrid", {"critic": "v", "multiplier": "q"}),
    ("ac", {"multiplier": "q-v"}),
    ("hybrid-online", {"multiplier": "q"}),
])
def test_every_critic_and_multiplier_runs_on_discrete_and_continuous(tmp_path, env, algo, overrides):
    base = {"num_envs": 2, "n_steps": 64, "batch_size": 64, "log_interval": 128} if algo == "hybrid" else {"log_interval": 100}
    agents.train(env, algo, seed=0, steps=256 if algo == "hybrid" else 200, out_dir=tmp_path, progress=False,
                 tensorboard=False, overrides={**base, **overrides})
    import csv
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert rows and np.isfinite(float(rows[-1]["policy_loss"])) and np.isfinite(float(rows[-1]["value_loss"]))
    if algo != "ac":
        assert rows[-1]["clipfrac"] != ""
