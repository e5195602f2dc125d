"""The deterministic policy of a trained agent (`agents.load_policy`) and deterministic evaluation."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from .checkpoint import CheckpointError, check_compatible, load_checkpoint, space_from_spec
from .config import ConfigError, make_config
from .normalize import ObsNormalizer
from .policies import Actor
from .rollout import make_env


class DeterministicPolicy:
    """policy(obs) -> the deterministic action for one unbatched observation (the
    checkpoint's observation normalisation applied, clipped to the action space).
    `policy.batch(obs)` does the same for a batch. (drivesim calls any callable
    obs -> action a policy; this is the one a trained agent gives.)"""

    def __init__(self, actor: Actor, obs_norm: ObsNormalizer, observation_space: gym.Space, action_space: gym.Space,
                 env_id: str, env_kwargs: dict[str, Any], algo: str = "", config: dict[str, Any] | None = None):
        self.actor = actor
        self.obs_norm = obs_norm
        self.observation_space = observation_space
        self.action_space = action_space
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)
        self.algo = algo
        self.config = dict(config or {})
        self.discrete = isinstance(action_space, gym.spaces.Discrete)

    @classmethod
    def from_agent(cls, agent, env_id: str, env_kwargs: dict[str, Any] | None = None) -> "DeterministicPolicy":
        """A frozen copy of an agent's current deterministic policy."""
        return cls(copy.deepcopy(agent.actor), copy.deepcopy(agent.obs_norm), agent.observation_space, agent.action_space,
                   env_id, env_kwargs or {}, agent.algo)

    @torch.no_grad()
    def batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32).reshape(len(obs), -1)
        mode = self.actor.dist(torch.from_numpy(self.obs_norm(obs))).mode().numpy()
        if self.discrete:
            return mode.astype(np.int64)
        return np.clip(mode, self.action_space.low, self.action_space.high).astype(self.action_space.dtype)

    def __call__(self, obs: np.ndarray):
        out = self.batch(np.asarray(obs, np.float32).reshape(1, -1))[0]
        return int(out) if self.discrete else out

    def __repr__(self) -> str:
        return f"DeterministicPolicy(algo={self.algo!r}, env_id={self.env_id!r}, observation_space={self.observation_space}, action_space={self.action_space})"


class MeanPolicy:
    """An ensemble driven as one policy: the mean of its members' deterministic actions
    (``policy(obs)`` for one observation, ``policy.batch(obs)`` for a batch), float32."""

    def __init__(self, members: list[DeterministicPolicy]):
        self.members = list(members)

    def batch(self, obs: np.ndarray) -> np.ndarray:
        return np.mean([p.batch(obs) for p in self.members], axis=0).astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.batch(np.asarray(obs, np.float32).reshape(1, -1))[0]

    @classmethod
    def of(cls, members: list[DeterministicPolicy]) -> "DeterministicPolicy | MeanPolicy":
        """One policy for ``members``: the member itself when there is one (its own actions, bit for
        bit, so a lone checkpoint's trajectories are unchanged), else their mean."""
        if not members:
            raise ValueError("MeanPolicy.of: no members")
        return members[0] if len(members) == 1 else cls(members)


def load_policy(path: str | Path) -> DeterministicPolicy:
    """Load the deterministic policy of a checkpoint (file, or a run directory holding
    checkpoint.pt). Never executes code from the file; raises CheckpointError."""
    ckpt = load_checkpoint(path)
    try:
        cfg = make_config(ckpt["algo"], ckpt["config"])
        obs_space = space_from_spec(ckpt["observation_space"])
        act_space = space_from_spec(ckpt["action_space"])
        obs_dim = int(np.prod(obs_space.shape))
        actor = Actor(obs_dim, act_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init, cfg.exploration, cfg.log_std_init)
        actor.load_state_dict(ckpt["agent"]["actor"])
        norm = ObsNormalizer(obs_space.shape)
        norm.load_state_dict(ckpt["agent"]["obs_norm"])
    except (ConfigError, KeyError, RuntimeError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} is inconsistent: {type(err).__name__}: {err}") from None
    actor.eval()
    return DeterministicPolicy(actor, norm, obs_space, act_space, ckpt["env_id"], ckpt["env_kwargs"], ckpt["algo"], ckpt["config"])


def evaluate(policy: DeterministicPolicy, episodes: int = 100, seed: int = 1_000_000, env_id: str | None = None, env_kwargs: dict[str, Any] | None = None,
             max_parallel: int = 25) -> np.ndarray:
    """Returns of `episodes` deterministic episodes; episode i is reset with seed + i.
    Episodes run in parallel batches (one batched forward pass per step)."""
    env_id = env_id or policy.env_id
    env_kwargs = policy.env_kwargs if env_kwargs is None else env_kwargs
    probe = make_env(env_id, env_kwargs)
    try:
        check_compatible(policy, probe, env_id)
    finally:
        probe.close()
    returns = np.zeros(episodes, np.float64)
    k = min(episodes, max_parallel)
    envs = gym.vector.SyncVectorEnv([lambda: make_env(env_id, env_kwargs) for _ in range(k)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    try:
        for start in range(0, episodes, k):
            n = min(k, episodes - start)
            obs, _ = envs.reset(seed=seed + start)
            alive = np.zeros(k, bool)
            alive[:n] = True
            while alive.any():
                actions = policy.batch(obs)
                obs, r, te, tr, _ = envs.step(actions)
                returns[start:start + n] += (r * alive)[:n]
                alive &= ~(te | tr)
    finally:
        envs.close()
    return returns

