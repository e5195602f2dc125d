"""Rollout collection, behind one small interface so that another collector (e.g. a Ray
one, with remote env workers) can replace the Gymnasium vector-env one without touching
the algorithms.

A collector steps `num_envs` environments with actions from an `act` callable and returns a
:class:`Rollout` of raw observations. Time-limit truncation is kept apart from termination,
and `next_obs` holds the true s_{t+1} (the final observation where an episode ended), so
the algorithms can bootstrap truncated steps from the critic.
"""

from __future__ import annotations

import functools
import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import gymnasium as gym
import numpy as np


class ActFn(Protocol):
    def __call__(self, obs: np.ndarray, episode_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """obs (N, obs_dim) raw; episode_start (N,) bool: a new episode begins at this obs.
        Returns (actions as sampled, actions sent to the env, per-env extras to store)."""


@dataclass
class FinishedEpisode:
    """An episode that ended during a rollout: its return, length and env."""

    ret: float
    length: int
    env_index: int


@dataclass
class Rollout:
    obs: np.ndarray  # (T, N, obs_dim) raw observation s_t at which a_t was taken
    actions: np.ndarray  # (T, N, ...) a_t as sampled (unclipped)
    rewards: np.ndarray  # (T, N) float32, raw
    terminated: np.ndarray  # (T, N) bool: s_{t+1} is terminal (no bootstrap)
    truncated: np.ndarray  # (T, N) bool: time limit; bootstrap from next_obs
    next_obs: np.ndarray  # (T, N, obs_dim) the true s_{t+1}
    last_obs: np.ndarray  # (N, obs_dim) the observation the next rollout starts from
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # (T, N, ...) from act
    episodes: list[FinishedEpisode] = field(default_factory=list)  # completed during this rollout

    @property
    def dones(self) -> np.ndarray:
        return self.terminated | self.truncated


class Collector(ABC):
    num_envs: int
    observation_space: gym.spaces.Box
    action_space: gym.Space

    @abstractmethod
    def collect(self, act: ActFn, n_steps: int) -> Rollout: ...

    def attach(self, agent) -> None:
        """Called once with the run's agent after it is made (a collector that keeps its own
        copy of the policy, `agents.pipeline.OverlappedCollector`, reads its weights)."""

    def describe(self) -> dict[str, Any]:
        """What the checkpoint records about how the rollouts were collected."""
        return {"kind": "local", "workers": 1}

    def close(self) -> None:  # pragma: no cover - trivial
        pass


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """gymnasium.make by id (an id "module:ns/Name-v0" imports its module first), with
    non-Box observations flattened to a flat Box."""
    env = gym.make(env_id, **(env_kwargs or {}))
    if not isinstance(env.observation_space, gym.spaces.Box) or len(env.observation_space.shape) != 1:
        env = gym.wrappers.FlattenObservation(env)
    return env


def make_vector_env(env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, vectorization: str = "sync") -> gym.vector.VectorEnv:
    """`num_envs` copies of the env as one Gymnasium vector env in SAME_STEP autoreset mode: on
    a done step the returned observation is already the reset one and `info["final_obs"]` the
    final one. vectorization: "sync", "async" (a process per env), or "auto": the env's own
    batched vector env (its registered `vector_entry_point`) where it has a SAME_STEP one with
    a flat Box observation, else "sync"."""
    if vectorization == "auto":
        batched = _batched_vector_env(env_id, env_kwargs, num_envs)
        if batched is not None:
            return batched
    fns = [functools.partial(make_env, env_id, env_kwargs) for _ in range(num_envs)]
    cls = gym.vector.AsyncVectorEnv if vectorization == "async" else gym.vector.SyncVectorEnv
    return cls(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def _batched_vector_env(env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int) -> gym.vector.VectorEnv | None:
    module, _, env_id = env_id.rpartition(":")  # "module:ns/Name-v0": gymnasium.make would import module
    if module:
        importlib.import_module(module)
    if getattr(gym.spec(env_id), "vector_entry_point", None) is None:
        return None
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **(env_kwargs or {}))
    obs_space = envs.single_observation_space
    if (envs.metadata.get("autoreset_mode") == gym.vector.AutoresetMode.SAME_STEP
            and isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        return envs
    envs.close()
    return None


class VectorEnvCollector(Collector):
    """Steps a vector env in SAME_STEP autoreset mode (see `make_vector_env`); `envs` replaces
    the one it would make (e.g. `agents.distributed`'s, whose sub-envs live in Ray actors)."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, seed: int, vectorization: str = "sync",
                 envs: gym.vector.VectorEnv | None = None):
        self.envs = envs if envs is not None else make_vector_env(env_id, env_kwargs, num_envs, vectorization)
        self.num_envs = num_envs
        self.observation_space = self.envs.single_observation_space
        self.action_space = self.envs.single_action_space
        self.action_space.seed(seed)
        self._obs, _ = self.envs.reset(seed=seed)
        self._episode_start = np.ones(num_envs, bool)
        self._ep_return = np.zeros(num_envs, np.float64)
        self._ep_length = np.zeros(num_envs, np.int64)

    def collect(self, act: ActFn, n_steps: int) -> Rollout:
        n, obs_shape = self.num_envs, self.observation_space.shape
        obs_buf = np.zeros((n_steps, n, *obs_shape), np.float32)
        next_buf = np.zeros_like(obs_buf)
        rew = np.zeros((n_steps, n), np.float32)
        term = np.zeros((n_steps, n), bool)
        trunc = np.zeros((n_steps, n), bool)
        actions_buf = None
        extras: dict[str, np.ndarray] = {}
        episodes: list[FinishedEpisode] = []
        for t in range(n_steps):
            obs_buf[t] = self._obs
            actions, env_actions, ex = act(self._obs, self._episode_start)
            if actions_buf is None:
                actions_buf = np.zeros((n_steps, *np.shape(actions)), np.asarray(actions).dtype)
                extras = {k: np.zeros((n_steps, *np.shape(v)), np.asarray(v).dtype) for k, v in ex.items()}
            actions_buf[t] = actions
            for k, v in ex.items():
                extras[k][t] = v
            obs, r, te, tr, info = self.envs.step(env_actions)
            rew[t], term[t], trunc[t] = r, te, tr
            done = te | tr
            next_obs = np.array(obs, np.float32, copy=True)
            if done.any():
                for i in np.flatnonzero(done):
                    next_obs[i] = info["final_obs"][i]
            next_buf[t] = next_obs
            self._ep_return += r
            self._ep_length += 1
            for i in np.flatnonzero(done):
                episodes.append(FinishedEpisode(float(self._ep_return[i]), int(self._ep_length[i]), int(i)))
            self._ep_return[done] = 0.0
            self._ep_length[done] = 0
            self._obs = obs
            self._episode_start = done
        return Rollout(obs_buf, actions_buf, rew, term, trunc, next_buf, np.array(self._obs, np.float32, copy=True), extras, episodes)

    def close(self) -> None:
        self.envs.close()
