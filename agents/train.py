"""The training loop shared by every algorithm: collect, learn, log, checkpoint.

    result = agents.train("CartPole-v1", "hybrid", seed=0, steps=100_000, out_dir="runs/cp")

The run directory holds `checkpoint.pt`, `episodes.csv` (one row per finished episode),
`metrics.csv` (training scalars), `tb/` (TensorBoard) and `config.toml` (the resolved config).
"""

from __future__ import annotations

import csv
import math
import os
import random
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from .algorithms import make_agent
from .checkpoint import CheckpointError, check_spaces, load_checkpoint, non_finite, save_checkpoint, space_spec
from .config import CommonConfig, ConfigError, config_class, make_config, resolve_config, to_dict
from .evaluate import Policy
from .rollout import Collector, VectorEnvCollector

METRIC_KEYS = ("step", "episodes", "time", "sps", "policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
               "explained_variance", "lr", "clip_eps", "q", "action_std", "recent_return")


LOSS_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl")


class DivergenceError(ConfigError):
    """Training diverged (a loss or a parameter became NaN or infinite): nothing non-finite is
    ever saved, so the run's last good checkpoint is kept. Usually a learning rate too high."""


def check_finite(agent, metrics: dict[str, float], step: int) -> None:
    """Raise DivergenceError naming the step and the loss (or the weights) that are not finite."""
    losses = [f"{k} = {metrics[k]}" for k in LOSS_KEYS if isinstance(metrics.get(k), float) and not math.isfinite(metrics[k])]
    weights = non_finite(agent.state_dict())
    if losses or weights:
        what = ", ".join(losses) if losses else f"non-finite weights in {', '.join(weights[:3])}"
        raise DivergenceError(f"training diverged by step {step:,}: {what}; nothing non-finite was saved "
                              "(the last good checkpoint is kept); try a smaller learning rate")


@dataclass
class TrainResult:
    episode_returns: list[float]
    episode_lengths: list[int]
    episode_end_steps: list[int]
    steps: int
    episodes: int
    train_seconds: float
    checkpoint: Path | None
    out_dir: Path | None
    config: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrainState:
    """What a callback sees. `train_seconds` excludes the time spent in callbacks."""

    agent: Any
    env_id: str
    env_kwargs: dict[str, Any]
    steps: int
    episodes: int
    train_seconds: float

    save_checkpoint: Callable[[Path], Path] | None = None
    """Writes a full, resumable checkpoint of the run as it is now to the given path."""

    def policy(self) -> Policy:
        return Policy.from_agent(self.agent, self.env_id, self.env_kwargs)


def usable_threads(wanted: int) -> int:
    """`torch_threads` capped at the cores this process may run on (more threads than cores
    only makes every thread wait: 1000 made training 100 times slower)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if wanted > cores:
        warnings.warn(f"config key 'torch_threads': {wanted} exceeds the {cores} cores available; using {cores}",
                      RuntimeWarning, stacklevel=3)
        return cores
    return wanted


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class _Loggers:
    def __init__(self, out_dir: Path | None, tensorboard: bool, append: bool):
        self.out_dir = out_dir
        self.tb = None
        self._ep_fh = self._m_fh = None
        if out_dir is None:
            return
        out_dir.mkdir(parents=True, exist_ok=True)
        mode = "a" if append else "w"
        new_ep = not (append and (out_dir / "episodes.csv").exists())
        new_m = not (append and (out_dir / "metrics.csv").exists())
        self._ep_fh = open(out_dir / "episodes.csv", mode, newline="")
        self._m_fh = open(out_dir / "metrics.csv", mode, newline="")
        self.ep = csv.writer(self._ep_fh)
        self.m = csv.DictWriter(self._m_fh, fieldnames=METRIC_KEYS, extrasaction="ignore")
        if new_ep:
            self.ep.writerow(["episode", "step", "return", "length", "time"])
        if new_m:
            self.m.writeheader()
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
                self.tb = SummaryWriter(str(out_dir / "tb"))
            except ImportError:  # pragma: no cover - tensorboard is a dependency
                self.tb = None

    def episode(self, index: int, step: int, ret: float, length: int, t: float) -> None:
        if self._ep_fh is not None:
            self.ep.writerow([index, step, f"{ret:.4f}", length, f"{t:.2f}"])
        if self.tb is not None:
            self.tb.add_scalar("charts/episode_return", ret, step)
            self.tb.add_scalar("charts/episode_length", length, step)

    def metrics(self, row: dict[str, float]) -> None:
        if self._m_fh is not None:
            self.m.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
            self._m_fh.flush()
            self._ep_fh.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("step", "episodes") and isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v)):
                    group = "charts" if k in ("sps", "recent_return", "lr", "clip_eps", "time") else "losses"
                    self.tb.add_scalar(f"{group}/{k}", v, row["step"])

    def close(self) -> None:
        for fh in (self._ep_fh, self._m_fh):
            if fh is not None:
                fh.close()
        if self.tb is not None:
            self.tb.close()


def train(env_id: str, algo: str, *, seed: int = 0, steps: int | None = None, episodes: int | None = None,
          out_dir: str | Path | None = None, config: CommonConfig | dict[str, Any] | None = None,
          config_file: str | Path | None = None, overrides: dict[str, Any] | None = None,
          env_kwargs: dict[str, Any] | None = None, progress: bool = True, tensorboard: bool = True,
          callback: Callable[[TrainState], bool | None] | None = None, callback_every: int = 10_000,
          collector: Collector | None = None, _resume: dict[str, Any] | None = None) -> TrainResult:
    """Train `algo` on the Gymnasium env `env_id` for `steps` env steps or `episodes` episodes.

    config: a config object or dict (else `config_file`, else the tuned preset for the env,
    else the defaults), then `overrides`. `callback(state)` runs every `callback_every` env
    steps; returning True stops training. `collector` replaces the vector-env collector."""
    if (steps is None) == (episodes is None):
        raise ConfigError("give exactly one budget: steps or episodes")
    if (steps is not None and steps <= 0) or (episodes is not None and episodes <= 0):
        raise ConfigError("the budget must be positive")
    env_kwargs = dict(env_kwargs or {})
    if isinstance(config, CommonConfig):
        cfg = make_config(algo, overrides or {}, base=config) if overrides else config
    elif isinstance(config, dict):
        cfg = make_config(algo, {**config, **(overrides or {})})
    else:
        cfg, _ = resolve_config(algo, env_id, config_file, overrides)
    if not isinstance(cfg, config_class(algo)):
        raise ConfigError(f"config of type {type(cfg).__name__} is not the config of algorithm {algo!r}")
    torch.set_num_threads(usable_threads(cfg.torch_threads))
    out = Path(out_dir) if out_dir is not None else None
    counters = {"steps": 0, "episodes": 0, "updates": 0, "train_seconds": 0.0, "seed": seed}
    if _resume is not None:
        counters.update(_resume["counters"])
        seed = int(counters["seed"])
    # a resumed run reseeds with a fresh but deterministic seed, so it does not replay its start
    run_seed = seed + 7919 * int(counters["updates"] > 0) * (1 + counters["steps"])
    seed_everything(run_seed)
    try:
        col = collector or VectorEnvCollector(env_id, env_kwargs, cfg.num_envs, run_seed, cfg.vectorization)
    except Exception as err:
        if type(err).__module__.startswith("gymnasium") or isinstance(err, (ModuleNotFoundError, ImportError)):
            raise ConfigError(f"cannot make env {env_id!r}: {type(err).__name__}: {err}") from None
        raise
    agent = make_agent(algo, cfg, col.observation_space, col.action_space)
    if _resume is not None:
        check_spaces(_resume, col.observation_space, col.action_space, env_id)
        agent.load_state_dict(_resume["agent"])
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        _write_config_toml(out / "config.toml", algo, env_id, env_kwargs, seed, cfg)
    log = _Loggers(out, tensorboard, append=_resume is not None)

    start_steps, start_eps = counters["steps"], counters["episodes"]
    target_steps = None if steps is None else start_steps + steps
    target_eps = None if episodes is None else start_eps + episodes
    ep_returns: list[float] = []
    ep_lengths: list[int] = []
    ep_steps: list[int] = []
    recent: list[float] = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=steps if steps is not None else episodes, unit="step" if steps is not None else "ep",
                   desc=f"{algo} {env_id}", dynamic_ncols=True, leave=True)
    per_collect = agent.rollout_len * cfg.num_envs
    next_log = counters["steps"] + cfg.log_interval
    next_cb = counters["steps"] + callback_every
    t_train = 0.0
    last_log_t, last_log_step = 0.0, counters["steps"]
    stop = False

    def remaining() -> float:
        if target_steps is not None:
            return max(0.0, 1.0 - (counters["steps"] - start_steps) / steps) if _resume is None else max(0.0, 1.0 - counters["steps"] / target_steps)
        return max(0.0, 1.0 - (counters["episodes"] - start_eps) / episodes) if _resume is None else max(0.0, 1.0 - counters["episodes"] / target_eps)

    def save(path: Path | None = None) -> Path | None:
        if path is None and out is None:
            return None
        check_finite(agent, {}, counters["steps"])  # never a NaN checkpoint over a good one
        counters["train_seconds"] = float(base_seconds + t_train)
        return save_checkpoint(path or out / "checkpoint.pt", {
            "algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "config": to_dict(cfg),
            "observation_space": space_spec(col.observation_space), "action_space": space_spec(col.action_space),
            "agent": agent.state_dict(), "counters": dict(counters),
        })

    base_seconds = float(counters["train_seconds"])
    diverged = False
    try:
        while not stop:
            t0 = time.perf_counter()
            rollout = col.collect(agent.act, agent.rollout_len)
            counters["steps"] += per_collect
            try:
                metrics = agent.learn(rollout, remaining())
            except RuntimeError as err:  # torch refuses an optimiser step of overflowing size
                if "overflow" not in str(err):
                    raise
                raise DivergenceError(f"training diverged at step {counters['steps']:,}: the optimiser step overflowed "
                                      f"({err}); nothing was saved; try a smaller learning rate") from None
            counters["updates"] += 1
            t_train += time.perf_counter() - t0
            for ep in rollout.episodes:
                counters["episodes"] += 1
                ep_returns.append(ep.ret)
                ep_lengths.append(ep.length)
                ep_steps.append(counters["steps"])
                recent.append(ep.ret)
                log.episode(counters["episodes"], counters["steps"], ep.ret, ep.length, base_seconds + t_train)
                if bar is not None and target_eps is not None:
                    bar.update(1)
            recent = recent[-100:]
            if bar is not None and target_steps is not None:
                bar.update(per_collect)
            if counters["steps"] >= next_log:
                next_log = counters["steps"] + cfg.log_interval
                if hasattr(agent, "flush_metrics"):
                    metrics = agent.flush_metrics()
                sps = (counters["steps"] - last_log_step) / max(t_train - last_log_t, 1e-9)
                last_log_t, last_log_step = t_train, counters["steps"]
                row = {"step": counters["steps"], "episodes": counters["episodes"], "time": base_seconds + t_train, "sps": sps, **metrics}
                if recent:
                    row["recent_return"] = float(np.mean(recent))
                log.metrics(row)
                check_finite(agent, metrics, counters["steps"])
                if bar is not None:
                    bar.set_postfix(sps=f"{sps:.0f}", ret=f"{np.mean(recent):.1f}" if recent else "-", refresh=False)
            if target_steps is not None and counters["steps"] >= target_steps:
                stop = True
            if target_eps is not None and counters["episodes"] >= target_eps:
                stop = True
            if callback is not None and (counters["steps"] >= next_cb or stop):
                next_cb = counters["steps"] + callback_every
                state = TrainState(agent, env_id, env_kwargs, counters["steps"], counters["episodes"], base_seconds + t_train,
                                   save_checkpoint=save)
                if callback(state):
                    stop = True
    except DivergenceError:
        diverged = True
        raise
    finally:
        ckpt_path = None if diverged else save()
        if bar is not None:
            bar.close()
        log.close()
        if collector is None:
            col.close()
    if target_eps is not None:  # vector envs may finish a few extra episodes in the last rollout
        extra = counters["episodes"] - target_eps
        if extra > 0:
            del ep_returns[len(ep_returns) - extra:], ep_lengths[len(ep_lengths) - extra:], ep_steps[len(ep_steps) - extra:]
    return TrainResult(ep_returns, ep_lengths, ep_steps, counters["steps"], counters["episodes"], base_seconds + t_train,
                       ckpt_path, out, to_dict(cfg))


def resume(out_dir: str | Path, *, steps: int | None = None, episodes: int | None = None, progress: bool = True,
           tensorboard: bool = True, env_id: str | None = None) -> TrainResult:
    """Continue the run in `out_dir` (its checkpoint.pt) for `steps` or `episodes` more.
    `env_id` replaces the checkpoint's (e.g. the same id without a ``module:`` prefix, so
    that no module named in the file is imported)."""
    out = Path(out_dir)
    ckpt = load_checkpoint(out / "checkpoint.pt" if out.is_dir() else out)
    run_dir = out if out.is_dir() else out.parent
    return train(env_id or ckpt["env_id"], ckpt["algo"], seed=int(ckpt["counters"].get("seed", 0)), steps=steps, episodes=episodes,
                 out_dir=run_dir, config=make_config(ckpt["algo"], ckpt["config"]), env_kwargs=ckpt["env_kwargs"],
                 progress=progress, tensorboard=tensorboard, _resume=ckpt)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def _write_config_toml(path: Path, algo: str, env_id: str, env_kwargs: dict, seed: int, cfg: CommonConfig) -> None:
    lines = [f"# drivesim train --algo {algo} --env {env_id} --seed {seed}", f"# env_kwargs = {env_kwargs!r}", "# usable as --config"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in to_dict(cfg).items()]
    path.write_text("\n".join(lines) + "\n")


__all__ = ["train", "resume", "TrainResult", "TrainState", "CheckpointError", "DivergenceError"]
