"""Networks: the actor (categorical or diagonal Gaussian, optionally with gSDE) and the
critics (state-value V(s), action-value q(s,a)). Actor and critic are separate MLPs with
orthogonal initialisation, as in CleanRL and SB3's default MlpPolicy."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F



def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str, ortho_init: bool, out_gain: float) -> nn.Sequential:
    act = {"tanh": nn.Tanh, "relu": nn.ReLU}[activation]
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), act()]
        last = h
    layers.append(nn.Linear(last, out_dim))
    if ortho_init:
        linears = [m for m in layers if isinstance(m, nn.Linear)]
        for i, lin in enumerate(linears):
            nn.init.orthogonal_(lin.weight, out_gain if i == len(linears) - 1 else math.sqrt(2))
            nn.init.zeros_(lin.bias)
    return nn.Sequential(*layers)


def forward_mlp(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """`net(x)` for an `mlp` (Linear, Tanh, ReLU layers), without nn.Module's per-call
    dispatch (about 2 us a layer, which the small nets' arithmetic does not dwarf): the same
    functions on the same weights, so the same numbers."""
    for layer in net:
        if isinstance(layer, nn.Linear):
            x = F.linear(x, layer.weight, layer.bias)
        elif isinstance(layer, nn.Tanh):
            x = torch.tanh(x)
        elif isinstance(layer, nn.ReLU):
            x = torch.relu(x)
        else:  # pragma: no cover - mlp makes no other layer
            x = layer(x)
    return x


def flat_dim(space: gym.Space) -> int:
    return int(np.prod(space.shape)) if isinstance(space, gym.spaces.Box) else int(space.n)


class ActionDist:
    """A batch of action distributions: categorical (from logits) or diagonal Gaussian
    (log-probabilities of a vector action summed over its dimensions). Written out rather
    than via torch.distributions, whose per-call overhead dominates one-sample updates."""

    _LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)

    def __init__(self, logits: torch.Tensor | None = None, mean: torch.Tensor | None = None, std: torch.Tensor | None = None):
        self.discrete = logits is not None
        if self.discrete:
            self.log_probs_all = torch.log_softmax(logits, -1)
        else:
            self.mean, self.std = mean, std

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return self.log_probs_all.gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
        z = (action - self.mean) / self.std
        return (-0.5 * z * z - torch.log(self.std) - self._LOG_SQRT_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        if self.discrete:
            return -(self.log_probs_all.exp() * self.log_probs_all).sum(-1)
        return (0.5 + self._LOG_SQRT_2PI + torch.log(self.std)).sum(-1).expand(self.mean.shape[:-1])

    def sample(self) -> torch.Tensor:
        with torch.no_grad():
            if self.discrete:
                return torch.multinomial(self.log_probs_all.exp().reshape(-1, self.log_probs_all.shape[-1]), 1).reshape(self.log_probs_all.shape[:-1])
            return self.mean + self.std * torch.randn_like(self.mean)

    def mode(self) -> torch.Tensor:
        return self.log_probs_all.argmax(-1) if self.discrete else self.mean

    @property
    def probs(self) -> torch.Tensor:
        return self.log_probs_all.exp()


class Actor(nn.Module):
    """pi_theta(a|s). Discrete: categorical over logits. Box: diagonal Gaussian whose mean is
    the network output; the std is a free parameter ('gaussian') or comes from gSDE
    (Raffin et al. 2022): noise = latent(s) @ W with W ~ N(0, sigma^2) held fixed for a
    while, so consecutive actions' noise is correlated through the slowly changing state,
    and a ~ N(mu(s), sum_i latent_i(s)^2 sigma_ij^2) exactly, so log-probs stay correct."""

    def __init__(self, obs_dim: int, action_space: gym.Space, hidden_sizes=(64, 64), activation="tanh", ortho_init=True,
                 exploration="gaussian", log_std_init=0.0):
        super().__init__()
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete and not isinstance(action_space, gym.spaces.Box):
            raise TypeError(f"unsupported action space {action_space}")
        act_dim = flat_dim(action_space)
        self.act_dim = act_dim
        self.gsde = (not self.discrete) and exploration == "gsde"
        net = mlp(obs_dim, tuple(hidden_sizes), act_dim, activation, ortho_init, 0.01)
        # Split so gSDE can read the last hidden layer (the "latent").
        self.body = nn.Sequential(*list(net)[:-1]) if hidden_sizes else nn.Identity()
        self.head = list(net)[-1]
        self.latent_dim = hidden_sizes[-1] if hidden_sizes else obs_dim
        if not self.discrete:
            shape = (self.latent_dim, act_dim) if self.gsde else (act_dim,)
            self.log_std = nn.Parameter(torch.full(shape, float(log_std_init)))

    def _latent(self, obs: torch.Tensor) -> torch.Tensor:
        return forward_mlp(self.body, obs) if isinstance(self.body, nn.Sequential) else obs

    def dist(self, obs: torch.Tensor) -> ActionDist:
        latent = self._latent(obs)
        out = F.linear(latent, self.head.weight, self.head.bias)
        if self.discrete:
            return ActionDist(logits=out)
        if self.gsde:
            # features detached as in SB3's default (learn_features=False)
            var = (latent.detach() ** 2) @ (self.log_std.exp() ** 2)
            return ActionDist(mean=out, std=torch.sqrt(var + 1e-6))
        return ActionDist(mean=out, std=self.log_std.exp().expand_as(out))

    def sample_noise_matrices(self, n: int) -> torch.Tensor:
        """gSDE: n exploration matrices W ~ N(0, sigma^2), shape (n, latent, act)."""
        std = self.log_std.detach().exp()
        return torch.randn(n, *std.shape) * std

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, ActionDist]:
        """Sample a batch of actions; returns (action, log_prob, dist). With gSDE, `noise`
        holds one exploration matrix per row of obs."""
        d = self.dist(obs)
        if self.gsde:
            latent = self._latent(obs)
            action = d.mean + torch.bmm(latent.unsqueeze(1), noise).squeeze(1)
        else:
            action = d.sample()
        return action, d.log_prob(action), d


class ValueCritic(nn.Module):
    """V_w(s)."""

    def __init__(self, obs_dim: int, hidden_sizes=(64, 64), activation="tanh", ortho_init=True):
        super().__init__()
        self.net = mlp(obs_dim, tuple(hidden_sizes), 1, activation, ortho_init, 1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return forward_mlp(self.net, obs).squeeze(-1)


class QCritic(nn.Module):
    """q_w(s,a). Discrete: one output per action (q_all). Box: (s, a) concatenated in."""

    def __init__(self, obs_dim: int, action_space: gym.Space, hidden_sizes=(64, 64), activation="tanh", ortho_init=True):
        super().__init__()
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if self.discrete:
            self.net = mlp(obs_dim, tuple(hidden_sizes), int(action_space.n), activation, ortho_init, 1.0)
        else:
            self.net = mlp(obs_dim + flat_dim(action_space), tuple(hidden_sizes), 1, activation, ortho_init, 1.0)

    def q_all(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return self.net(obs).gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
        return self.net(torch.cat([obs, action], -1)).squeeze(-1)

    def expected(self, obs: torch.Tensor, actor: Actor, env_action_fn, n_samples: int = 8) -> torch.Tensor:
        """E_{a~pi(.|s)} q(s,a): exact for discrete actions, a Monte-Carlo mean otherwise."""
        d = actor.dist(obs)
        if self.discrete:
            return (d.probs * self.q_all(obs)).sum(-1)
        qs = [self.forward(obs, env_action_fn(d.sample())) for _ in range(n_samples)]
        return torch.stack(qs).mean(0)
