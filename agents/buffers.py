"""Return and advantage targets, and minibatch iteration over a flattened rollout.

All arrays are time-major (T, N). `terminated[t]` means s_{t+1} is terminal (target r_t);
`dones[t]` (terminated or truncated) cuts the recursion. A truncated step keeps the
bootstrap gamma * V(s_{t+1}) from the true final observation."""

from __future__ import annotations

from typing import Iterator

import numpy as np
import torch


def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, terminated: np.ndarray, dones: np.ndarray,
        gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation. values[t] = V(s_t), next_values[t] = V(s_{t+1}).
    Returns (advantages, returns = advantages + values)."""
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1:], np.float32)
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * next_values[t] * (1.0 - terminated[t]) - values[t]
        last = delta + gamma * lam * (1.0 - dones[t]) * last
        adv[t] = last
    return adv, adv + values


def td0_targets(rewards: np.ndarray, next_q: np.ndarray, terminated: np.ndarray, gamma: float) -> np.ndarray:
    """SARSA TD(0) targets r_t + gamma * q(s_{t+1}, a_{t+1}), with q = 0 after termination
    (a truncated step keeps its bootstrap)."""
    return (rewards + gamma * next_q * (1.0 - terminated)).astype(np.float32)


def minibatches(batch: dict[str, torch.Tensor], batch_size: int, generator: torch.Generator | None = None) -> Iterator[dict[str, torch.Tensor]]:
    """Shuffled minibatches covering the batch once (the last one may be smaller). The batch
    is permuted once, then sliced: views, not one gather per tensor and minibatch."""
    n = next(iter(batch.values())).shape[0]
    perm = torch.randperm(n, generator=generator)
    shuffled = {k: v[perm] for k, v in batch.items()}
    for start in range(0, n, batch_size):
        yield {k: v[start:start + batch_size] for k, v in shuffled.items()}


def explained_variance(pred: np.ndarray, target: np.ndarray) -> float:
    var = np.var(target)
    return float("nan") if var == 0 else float(1 - np.var(target - pred) / var)
