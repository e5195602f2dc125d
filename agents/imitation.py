"""Imitation before reinforcement: DAgger (Ross, Gordon & Bagnell 2011) from an expert that
may see more than the policy does (a "privileged" teacher, as in Chen et al. 2019,
"Learning by cheating").

    stats = imitate(agent, envs, expert, ImitationConfig(steps=1_000_000), seed=0)

Each round drives the vector env ``envs`` for ``steps / rounds`` steps with a mixture: in each
sub-env and at each step, the expert's action with probability ``beta`` (1 in the first round,
then ``beta_decay`` times the last, never below ``beta_min``), the student's deterministic action otherwise. Every state
visited is labelled with the expert's action, and the student's actor is then fitted to *all*
labels so far (the aggregated data set): the mean action by squared error for a Box action
space, the logits by cross-entropy for a Discrete one. So the later rounds gather the states
that the student's own mistakes lead to, with what the expert would do there: the
compounding error of plain behaviour cloning is what DAgger removes.

The observation normaliser is updated with every round's observations (the statistics a later
RL run continues from); the critic and the action noise are left as they are. Train the critic
before the actor moves (``critic_warmup``, agents/config.py) when RL follows, so that the first
policy updates are not driven by an untrained critic's advantages.

This module is env-agnostic: the expert is any ``expert(obs, episode_start) -> actions``
(``(num_envs, *action_shape)``) that reads what it needs itself, or ``None`` when the envs label
their own observations in ``info["expert_action"]`` (at reset and at every step), which lets
an expert that reads the env's state run in the env's worker processes. drivesim's command
line wires its reference driver in (``drivesim train --imitate STEPS``; with
``--set vectorization=async``, as ``drivesim.driver.ExpertLabels`` in each worker process).
An optional ``weigh(obs, episode_start, info) -> weights`` (``(num_envs,)``, each >= 0) gives each
state its weight in the fit: a rare state that matters (drivesim: a car or a box the expert
drives round, ``--imitate-hazard-weight``) can count for more than a plain stretch of road.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

from .config import ConfigError

Expert = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``weigh(obs, episode_start, info) -> (num_envs,)`` weights of the states just labelled
Weigh = Callable[[np.ndarray, np.ndarray, dict], np.ndarray]
#: where envs that label their own observations put the label (``expert=None``)
EXPERT_KEY = "expert_action"


def _info_labels(info: dict) -> np.ndarray:
    labels, given = info.get(EXPERT_KEY), info.get("_" + EXPERT_KEY)
    if labels is None or (given is not None and not np.all(given)):
        raise ValueError(f"imitate(expert=None): every sub-env must give info[{EXPERT_KEY!r}] at reset and at every "
                         "step (wrap the env so that it labels its observations, e.g. drivesim.driver.ExpertLabels)")
    return np.asarray(labels)


@dataclass
class ImitationConfig:
    """The DAgger schedule and the regression that fits the actor."""

    steps: int = 1_000_000
    """Labelled env steps in all (every sub-env's steps count)."""
    rounds: int = 10
    """Rounds of (drive, label, fit); each drives ``steps / rounds`` steps."""
    beta_decay: float = 0.5
    """The expert drives with probability 1 in round 0 and ``beta_decay ** i`` in round i."""
    beta_min: float = 0.0
    """A floor under the expert's share: round i's is ``max(beta_min, beta_decay ** i)``. Above 0,
    the expert goes on driving part of every round, so the states it drives into (drivesim: past a
    car, round a box) stay a share of the aggregated data set however many rounds follow, rather
    than being outnumbered by the states the student's own mistakes lead to."""
    epochs: int = 4
    """Passes over the aggregated data set after each round."""
    batch_size: int = 1024
    """Samples per gradient step."""
    lr: float = 1e-3
    """Adam learning rate of the fit (its own optimiser: the agent's is left for RL)."""
    action_weights: tuple[float, ...] | None = None
    """Box actions: a weight per action dimension in the squared error (None: all 1). An expert
    whose one action is a high-gain feedback (drivesim's throttle: 0.6 per m/s of speed error)
    gives labels the student cannot match closely; their error would swamp a small, important
    one (steering round a box)."""
    clip_aware: bool = False
    """Box actions: fit the action the env executes. A label at a bound of the action space (full
    throttle, full brake, full lock) is met by any mean at or beyond that bound, which the env clips
    to it, so only a mean short of the bound is an error there. Plain squared error (False) pulls a
    student's mean in from the bound wherever neighbouring labels are not saturated: a student
    that rolls at 0.9 throttle where its teacher says 1.0 (bench/RESULTS.md,
    "Weighting the teachers, and fitting the clipped action")."""

    def validate(self) -> None:
        for name in ("steps", "rounds", "epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(f"imitation {name}: must be a positive whole number, got {value!r}")
        for name in ("beta_decay", "beta_min"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ConfigError(f"imitation {name}: must be in [0, 1], got {value!r}")
        if not isinstance(self.clip_aware, bool):
            raise ConfigError(f"imitation clip_aware: must be true or false, got {self.clip_aware!r}")
        if not self.lr > 0:
            raise ConfigError(f"imitation lr: must be > 0, got {self.lr!r}")
        w = self.action_weights
        if w is not None and (not w or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0
                                                and np.isfinite(x) for x in w) or not any(x > 0 for x in w)):
            raise ConfigError(f"imitation action_weights: must be numbers >= 0, not all 0, got {w!r}")


@dataclass
class RoundStats:
    """One DAgger round: what drove, how the student did on its new states, and the fit."""

    round: int
    beta: float
    steps: int
    episodes: int
    """Episodes that ended in the round."""
    terminated: float
    """Share of them that were terminated (a crash, for drivesim), not truncated."""
    new_state_loss: float
    """The student's loss on the round's new labels before fitting them (its on-policy error)."""
    fit_loss: float
    """The loss on the aggregated data set after the fit."""
    seconds: float
    """The round's wall time: collecting its labelled steps, then the fit."""
    fit_seconds: float
    """Of it, the fit's: normalising the aggregated data and the passes over it, which grow with every round."""


def _state_weights(values, n: int) -> np.ndarray:
    """``weigh``'s answer, checked: ``n`` finite weights >= 0."""
    w = np.asarray(values, dtype=np.float32)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"imitate: weigh must give {n} finite weights >= 0 (one a sub-env), got {values!r}")
    return w


def _policy_loss(actor, obs_n: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None,
                 bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
                 state_weights: torch.Tensor | None = None) -> torch.Tensor:
    """The fit's loss; ``state_weights`` (one a sample): their weighted mean instead of the mean."""
    d = actor.dist(obs_n)
    if actor.discrete:
        per_state = -d.log_prob(target)
    else:
        err = d.mean - target
        if bounds is not None:  # ImitationConfig.clip_aware: beyond a saturated label's bound is no error
            low, high = bounds
            err = torch.where(target >= high, err.clamp(max=0.0), torch.where(target <= low, err.clamp(min=0.0), err))
        err = err ** 2
        per_state = (err if weights is None else err * weights).sum(-1)
    if state_weights is None:
        return per_state.mean()
    return (per_state * state_weights).sum() / state_weights.sum().clamp(min=1e-12)


def imitate(agent, envs: gym.vector.VectorEnv, expert: Expert | None, cfg: ImitationConfig, seed: int = 0,
            report: Callable[[RoundStats], None] | None = None, weigh: Weigh | None = None) -> list[RoundStats]:
    """Fit ``agent``'s actor (and observation normaliser) to ``expert`` by DAgger on ``envs``
    (a SAME_STEP-autoreset vector env of the agent's spaces; ``expert=None``: the envs' own
    ``info["expert_action"]``); returns one RoundStats per round, also passed to ``report`` as
    each round ends. ``weigh``: each state's weight in the fit (None: all alike); the losses
    reported are then weighted means."""
    cfg.validate()
    n = envs.num_envs
    per_round = max(1, cfg.steps // cfg.rounds // n)  # policy steps of each sub-env per round
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.Adam(agent.actor.parameters(), lr=cfg.lr)
    discrete = agent.discrete
    weights = None
    if cfg.action_weights is not None and not discrete:
        shape = envs.single_action_space.shape
        if len(cfg.action_weights) != int(np.prod(shape)):
            raise ConfigError(f"imitation action_weights: {len(cfg.action_weights)} given, the action space has "
                              f"{int(np.prod(shape))} dimensions")
        weights = torch.tensor(cfg.action_weights, dtype=torch.float32).reshape(shape)
    bounds = None
    if cfg.clip_aware and not discrete:
        space = envs.single_action_space
        bounds = (torch.as_tensor(space.low, dtype=torch.float32), torch.as_tensor(space.high, dtype=torch.float32))
    obs_chunks: list[np.ndarray] = []
    label_chunks: list[np.ndarray] = []
    weight_chunks: list[np.ndarray] = []
    obs, info = envs.reset(seed=seed)
    episode_start = np.ones(n, bool)
    out: list[RoundStats] = []
    for i in range(cfg.rounds):
        t0 = time.perf_counter()
        beta = max(cfg.beta_min, cfg.beta_decay ** i)
        obs_buf = np.zeros((per_round, n, *obs.shape[1:]), np.float32)
        label_buf = None
        weight_buf = np.ones((per_round, n), np.float32)
        episodes = terminated = 0
        for t in range(per_round):
            labels = np.asarray(expert(obs, episode_start)) if expert is not None else _info_labels(info)
            if label_buf is None:
                label_buf = np.zeros((per_round, *labels.shape), labels.dtype)
            obs_buf[t], label_buf[t] = obs, labels
            if weigh is not None:
                weight_buf[t] = _state_weights(weigh(obs, episode_start, info), n)
            actions = labels
            if beta < 1.0:
                student = agent.deterministic(obs)
                use_expert = (rng.random(n) < beta).reshape((n,) + (1,) * (labels.ndim - 1))
                actions = np.where(use_expert, labels, student)
            obs, _, term, trunc, info = envs.step(actions)
            episode_start = term | trunc
            episodes += int(episode_start.sum())
            terminated += int(term.sum())
        t_fit = time.perf_counter()
        new_obs = obs_buf.reshape(per_round * n, *obs.shape[1:])
        new_labels = label_buf.reshape(per_round * n, *label_buf.shape[2:])
        new_weights = torch.from_numpy(weight_buf.reshape(per_round * n)) if weigh is not None else None
        agent.obs_norm.update(new_obs)
        with torch.no_grad():
            new_loss = float(_policy_loss(agent.actor, torch.from_numpy(agent.obs_norm(new_obs)),
                                          torch.from_numpy(new_labels), weights, bounds, new_weights))
        obs_chunks.append(new_obs)
        label_chunks.append(new_labels)
        data_obs = torch.from_numpy(agent.obs_norm(np.concatenate(obs_chunks)))
        data_labels = torch.from_numpy(np.concatenate(label_chunks))
        data_weights = None
        if weigh is not None:
            weight_chunks.append(new_weights)
            data_weights = torch.cat(weight_chunks)
        if not discrete:
            data_labels = data_labels.float()
        size = len(data_obs)
        for _ in range(cfg.epochs):
            perm = torch.randperm(size, generator=generator)
            for start in range(0, size, cfg.batch_size):
                idx = perm[start:start + cfg.batch_size]
                loss = _policy_loss(agent.actor, data_obs[idx], data_labels[idx], weights, bounds,
                                    None if data_weights is None else data_weights[idx])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
        with torch.no_grad():
            fit = float(_policy_loss(agent.actor, data_obs, data_labels, weights, bounds, data_weights))
        end = time.perf_counter()
        stats = RoundStats(i, beta, per_round * n, episodes, terminated / episodes if episodes else 0.0, new_loss, fit,
                           end - t0, end - t_fit)
        out.append(stats)
        if report is not None:
            report(stats)
    return out
