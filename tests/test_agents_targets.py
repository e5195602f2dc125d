"""TD(0) and GAE targets against hand-computed values, truncation included, and the
collector's handling of time limits."""

import numpy as np
import pytest

from agents.buffers import gae, td0_targets
from agents.rollout import VectorEnvCollector


def col(*xs):
    return np.array(xs, np.float32).reshape(-1, 1)


def test_gae_bootstraps_a_truncated_step_and_cuts_the_recursion():
    # step 1 ends its episode by the time limit: bootstrap from V(final obs) = 2.0, no carry-over
    rewards, values = col(1, 1, 1), col(0.5, 0.6, 0.7)
    next_values = col(0.6, 2.0, 0.8)
    terminated, dones = col(0, 0, 0), col(0, 1, 0)
    adv, ret = gae(rewards, values, next_values, terminated, dones, gamma=0.9, lam=0.8)
    a2 = 1 + 0.9 * 0.8 - 0.7
    a1 = 1 + 0.9 * 2.0 - 0.6
    a0 = (1 + 0.9 * 0.6 - 0.5) + 0.9 * 0.8 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + values, rtol=1e-6)


def test_gae_does_not_bootstrap_a_terminal_step():
    rewards, values = col(1, 1, 1), col(0.5, 0.6, 0.7)
    next_values = col(0.6, 2.0, 0.8)
    terminated = dones = col(0, 1, 0)
    adv, _ = gae(rewards, values, next_values, terminated, dones, gamma=0.9, lam=0.8)
    a1 = 1 - 0.6
    assert adv[1, 0] == pytest.approx(a1)
    assert adv[0, 0] == pytest.approx((1 + 0.9 * 0.6 - 0.5) + 0.9 * 0.8 * a1)


def test_gae_lambda_one_is_the_discounted_return_minus_value():
    rewards, values = col(1, 2, 3), col(0, 0, 0)
    adv, _ = gae(rewards, values, col(0, 0, 10), col(0, 0, 0), col(0, 0, 0), gamma=0.5, lam=1.0)
    assert adv[0, 0] == pytest.approx(1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 10)


def test_td0_targets_truncation_bootstraps_termination_does_not():
    rewards, next_q = col(1, 1, 1), col(5, 5, 5)
    terminated = col(0, 1, 0)  # step 2 is a truncation: still bootstrapped
    np.testing.assert_allclose(td0_targets(rewards, next_q, terminated, 0.9)[:, 0], [5.5, 1.0, 5.5])


def test_collector_flags_truncation_and_keeps_the_final_observation():
    c = VectorEnvCollector("CartPole-v1", {"max_episode_steps": 5}, num_envs=2, seed=3)
    act = lambda obs, start: (np.zeros(len(obs), np.int64), np.zeros(len(obs), np.int64), {})  # noqa: E731
    # pushing left for 5 steps does not topple the pole: the episode is truncated, not terminated
    r = c.collect(act, 7)
    assert r.truncated[4].all() and not r.terminated[:5].any()
    assert not r.truncated[:4].any()
    # next_obs at the truncated step is the final observation, not the reset one
    assert not np.allclose(r.next_obs[4], r.obs[5])
    np.testing.assert_allclose(r.next_obs[:4], r.obs[1:5])
    assert [e.length for e in r.episodes] == [5, 5]
    c.close()
