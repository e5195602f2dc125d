"""What every algorithm shares: the actor, observation normalisation, reward scaling,
gSDE noise bookkeeping, sampling actions for a collector, and checkpoint state."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..config import CommonConfig
from ..normalize import ObsNormalizer, RewardScaler
from ..policies import Actor


class Agent:
    """Base class. Subclasses set `rollout_len` (steps per env per collect) and implement
    `learn(rollout, progress_remaining) -> dict of scalars` and `_modules()`; an agent
    that accumulates its scalars over many updates returns them from `flush_metrics`."""

    config_class: type[CommonConfig] = CommonConfig
    rollout_len: int = 1

    @property
    def algo(self) -> str:
        return self.config_class.algo

    def __init__(self, cfg: CommonConfig, observation_space: gym.spaces.Box, action_space: gym.Space):
        self.cfg = cfg
        self.observation_space = observation_space
        self.action_space = action_space
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        self.obs_dim = int(np.prod(observation_space.shape))
        self.actor = Actor(self.obs_dim, action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init, cfg.exploration, cfg.log_std_init)
        self.obs_norm = ObsNormalizer(observation_space.shape, cfg.normalize_obs, cfg.clip_obs, cfg.obs_norm_min_std)
        self.reward_scaler = RewardScaler(cfg.num_envs, cfg.gamma, cfg.normalize_reward)
        self._noise: torch.Tensor | None = None  # gSDE exploration matrices, one per env
        self._noise_age = np.zeros(cfg.num_envs, np.int64)
        if not self.discrete:
            self._low = action_space.low.astype(np.float32)
            self._high = action_space.high.astype(np.float32)

    # ----- acting -------------------------------------------------------------------
    def to_env(self, actions: np.ndarray) -> np.ndarray:
        """What goes to the env: ints for Discrete, clipped to the bounds for Box (the
        unclipped sample is what the log-probability is of)."""
        if self.discrete:
            return np.asarray(actions, np.int64)
        return np.clip(actions, self._low, self._high)

    def to_env_torch(self, actions: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return actions
        return torch.clamp(actions, torch.from_numpy(self._low), torch.from_numpy(self._high))

    def _refresh_noise(self, episode_start: np.ndarray) -> None:
        if not self.actor.gsde:
            return
        n = len(episode_start)
        if self._noise is None or self._noise.shape[0] != n:
            self._noise = self.actor.sample_noise_matrices(n)
            self._noise_age = np.zeros(n, np.int64)
            return
        freq = self.cfg.sde_sample_freq
        resample = episode_start.copy()
        if freq > 0:
            resample |= self._noise_age >= freq
        if resample.any():
            idx = np.flatnonzero(resample)
            self._noise[idx] = self.actor.sample_noise_matrices(len(idx))
            self._noise_age[idx] = 0

    def sample_actions(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        action, logp, _ = self.actor.sample(obs_n, self._noise if self.actor.gsde else None)
        self._noise_age += 1
        return action, logp

    def act(self, obs: np.ndarray, episode_start: np.ndarray):
        """The collector's act function: normalise (updating the statistics), sample."""
        self.obs_norm.update(obs)
        obs_n = self.obs_norm(obs)
        self._refresh_noise(episode_start)
        action, logp = self.sample_actions(torch.from_numpy(obs_n))
        a = action.numpy()
        return a, self.to_env(a), {"obs_n": obs_n, "logp": logp.numpy()}

    @torch.no_grad()
    def deterministic(self, obs: np.ndarray) -> np.ndarray:
        d = self.actor.dist(torch.from_numpy(self.obs_norm(obs)))
        return self.to_env(d.mode().numpy())

    def flush_metrics(self) -> dict[str, float]:
        """Scalars accumulated since the last call (the trainer calls it when it logs)."""
        return {}

    def exploration_metrics(self) -> dict[str, float]:
        """The mean action std of a continuous policy (nothing for a discrete one)."""
        if self.discrete:
            return {}
        return {"action_std": float(self.actor.log_std.detach().exp().mean())}

    def scale_rewards(self, rollout) -> np.ndarray:
        out = np.zeros_like(rollout.rewards)
        for t in range(rollout.rewards.shape[0]):
            out[t] = self.reward_scaler(rollout.rewards[t], rollout.dones[t])
        return out

    def normalized_next_obs(self, rollout, obs_n: np.ndarray) -> np.ndarray:
        """s_{t+1} normalised: the stored obs_n[t+1] where the episode goes on (exactly what
        the policy saw), the final observation normalised now where it ended."""
        nxt = self.obs_norm(rollout.next_obs)
        cont = ~rollout.dones[:-1]
        nxt[:-1][cont] = obs_n[1:][cont]
        return nxt

    # ----- checkpoint state ---------------------------------------------------------
    def _modules(self) -> dict[str, Any]:
        """name -> object with state_dict / load_state_dict (nets and optimisers)."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        state = {name: m.state_dict() for name, m in self._modules().items()}
        state["obs_norm"] = self.obs_norm.state_dict()
        state["reward_scaler"] = self.reward_scaler.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, m in self._modules().items():
            if name == "critic" and name not in state:
                continue  # an imitation's checkpoint leaves out the critic it never trained: it stays as initialised
            m.load_state_dict(state[name])
        self.obs_norm.load_state_dict(state["obs_norm"])
        self.reward_scaler.load_state_dict(state["reward_scaler"])


def linear(initial: float):
    """A schedule: progress_remaining (1 -> 0) -> value."""
    return lambda progress_remaining: initial * progress_remaining


def constant(initial: float):
    return lambda progress_remaining: initial


def schedule(kind: str, initial: float):
    return linear(initial) if kind == "linear" else constant(initial)
