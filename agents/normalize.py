"""Running statistics for observation normalisation and reward scaling (saved in checkpoints)."""

from __future__ import annotations

import numpy as np
import torch


class RunningMeanStd:
    """Parallel (Chan et al.) running mean and variance, float64."""

    def __init__(self, shape: tuple[int, ...] = ()):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        # x.mean(0) and x.var(0) as numpy computes them (the same sums in the same order),
        # without their Python wrappers: the policy calls this at every env step
        n = x.shape[0]
        batch_mean = np.add.reduce(x, axis=0) / n
        d = x - batch_mean
        batch_var = np.add.reduce(np.multiply(d, d, out=d), axis=0) / n
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var = m2 / total
        self.count = total

    def state_dict(self) -> dict:
        return {"mean": torch.tensor(np.asarray(self.mean, np.float64)), "var": torch.tensor(np.asarray(self.var, np.float64)), "count": float(self.count)}

    def load_state_dict(self, state: dict) -> None:
        self.mean = np.asarray(state["mean"].numpy(), np.float64)
        self.var = np.asarray(state["var"].numpy(), np.float64)
        self.count = float(state["count"])


class ObsNormalizer:
    """(obs - mean) / max(sqrt(var + eps), min_std), clipped; the identity when disabled.

    ``min_std`` (0: none) keeps a sparse reading, one that is almost always 0 (a closing speed
    on a ray that seldom hits a car), from being divided by a tiny running std: with it, every
    non-zero value would land on the clip, and the reading would keep only its sign."""

    def __init__(self, shape: tuple[int, ...], enabled: bool = True, clip: float = 10.0, min_std: float = 0.0):
        self.enabled = enabled
        self.clip = clip
        self.min_std = float(min_std)
        self.rms = RunningMeanStd(shape)

    def update(self, obs: np.ndarray) -> None:
        if self.enabled:
            self.rms.update(obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if not self.enabled:
            return obs
        std = np.sqrt(self.rms.var + 1e-8)
        if self.min_std > 0.0:
            std = np.maximum(std, self.min_std)
        out = (obs - self.rms.mean) / std
        # np.clip, without its Python wrapper (max then min: the same values, NaN kept)
        np.maximum(out, -self.clip, out=out)
        return np.minimum(out, self.clip, out=out).astype(np.float32)

    def state_dict(self) -> dict:
        state = {"enabled": self.enabled, "clip": float(self.clip), "rms": self.rms.state_dict()}
        if self.min_std > 0.0:  # only then: the state (and the fingerprints over it) of a normaliser without one is unchanged
            state["min_std"] = self.min_std
        return state

    def load_state_dict(self, state: dict) -> None:
        self.enabled = bool(state["enabled"])
        self.clip = float(state["clip"])
        self.min_std = float(state.get("min_std", 0.0))  # checkpoints before the key had none
        self.rms.load_state_dict(state["rms"])


class RewardScaler:
    """Divides rewards by the running std of the discounted return (SB3 VecNormalize's
    norm_reward): keeps value targets O(1) whatever the reward scale."""

    def __init__(self, num_envs: int, gamma: float, enabled: bool = False, clip: float = 10.0):
        self.enabled = enabled
        self.gamma = gamma
        self.clip = clip
        self.rms = RunningMeanStd(())
        self.returns = np.zeros(num_envs, np.float64)

    def __call__(self, rewards: np.ndarray, dones: np.ndarray, update: bool = True) -> np.ndarray:
        rewards = np.asarray(rewards, np.float64)
        if not self.enabled:
            return rewards.astype(np.float32)
        if update:
            self.returns = self.returns * self.gamma + rewards
            self.rms.update(self.returns)
            self.returns[np.asarray(dones, bool)] = 0.0
        return np.clip(rewards / np.sqrt(self.rms.var + 1e-8), -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {"enabled": self.enabled, "rms": self.rms.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.enabled = bool(state["enabled"])
        self.rms.load_state_dict(state["rms"])
