"""The three objectives of agents/objectives.py: where the hybrid's gradient vanishes, where
PPO's does not, and the hybrid = vanilla identity at ratio 1."""

import math

import gymnasium as gym
import pytest
import torch

from agents.objectives import hybrid_loss, ppo_clip_loss, ratio_diagnostics, vanilla_ac_loss
from agents.policies import Actor

EPS = 0.2


def grad_wrt_logp(loss_fn, ratio: float, mult: float) -> float:
    logp_old = torch.tensor([-1.0])
    logp = (logp_old + math.log(ratio)).clone().requires_grad_(True)
    loss_fn(logp, logp_old, torch.tensor([mult])).backward()
    return logp.grad.item()


hybrid = lambda lp, lo, m: hybrid_loss(lp, lo, m, EPS)  # noqa: E731
ppo = lambda lp, lo, m: ppo_clip_loss(lp, lo, m, EPS)  # noqa: E731


@pytest.mark.parametrize("ratio", [0.5, 0.79, 1.21, 1.5, 3.0])
@pytest.mark.parametrize("mult", [2.0, -2.0])
def test_hybrid_gradient_is_zero_outside_the_clip_range_for_either_sign(ratio, mult):
    assert grad_wrt_logp(hybrid, ratio, mult) == 0.0


@pytest.mark.parametrize("ratio", [0.85, 1.0, 1.15])
@pytest.mark.parametrize("mult", [2.0, -2.0])
def test_hybrid_gradient_inside_the_clip_range_is_the_vanilla_one(ratio, mult):
    # d/dlogp [-log(rho) * m] = -m, with no importance weight in front
    assert grad_wrt_logp(hybrid, ratio, mult) == pytest.approx(-mult)


def test_ppo_keeps_its_one_sided_gradient_outside_the_clip_range():
    # ratio above 1+eps: clipped (zero gradient) when A > 0, kept (weighted by rho) when A < 0
    assert grad_wrt_logp(ppo, 1.5, 2.0) == 0.0
    assert grad_wrt_logp(ppo, 1.5, -2.0) == pytest.approx(1.5 * 2.0)
    # ratio below 1-eps: kept when A > 0, clipped when A < 0
    assert grad_wrt_logp(ppo, 0.5, 2.0) == pytest.approx(-0.5 * 2.0)
    assert grad_wrt_logp(ppo, 0.5, -2.0) == 0.0
    # where the hybrid drops the sample PPO still pushes: the two objectives differ
    assert grad_wrt_logp(hybrid, 1.5, -2.0) == 0.0


@pytest.mark.parametrize("space", [gym.spaces.Discrete(3), gym.spaces.Box(-1, 1, (2,))])
def test_hybrid_step_at_ratio_one_equals_vanilla_actor_critic_step(space):
    torch.manual_seed(0)
    actor = Actor(4, space, (16, 16))
    obs = torch.randn(32, 4)
    d = actor.dist(obs)
    actions = d.sample()
    q = torch.randn(32)

    def grads(loss_fn):
        actor.zero_grad()
        logp = actor.dist(obs).log_prob(actions)
        loss_fn(logp).backward()
        return [p.grad.clone() for p in actor.parameters()]

    logp_old = d.log_prob(actions).detach()  # theta_old == theta: ratio exactly 1
    g_vanilla = grads(lambda lp: vanilla_ac_loss(lp, q))
    g_hybrid = grads(lambda lp: hybrid_loss(lp, logp_old, q, EPS))
    for a, b in zip(g_vanilla, g_hybrid):
        assert torch.allclose(a, b, atol=1e-6)
    assert any(g.abs().sum() > 0 for g in g_vanilla)


def test_ratio_diagnostics():
    lo = torch.zeros(4)
    lp = torch.log(torch.tensor([1.0, 1.1, 1.5, 0.5]))
    kl, clipfrac = ratio_diagnostics(lp, lo, 0.2)
    assert clipfrac == pytest.approx(0.5)
    assert kl > 0
