"""The training loop shared by every algorithm: collect, learn, log, checkpoint.

    result = agents.train("CartPole-v1", "hybrid", seed=0, steps=100_000, out_dir="runs/cp")
    result = agents.resume("runs/cp", steps=50_000)      # 50,000 more, from its checkpoint

`train` resolves the config and the `Budget`, then runs a `_Run`: it seeds, makes the
collector and the agent (restoring them from a `RunState` when resuming), and loops
collect -> learn -> record episodes -> log -> callback until the budget is spent, saving
the checkpoint at the end whatever happens. A `RunState` is where a run stands (its
counters, saved in every checkpoint); `resume` is `train(..., resume_from=RunState.from_checkpoint(ckpt))`.
The run directory's files are described in agents/runlog.py.

Why this module is long: the loop, the run's state and resuming (which config keys a resumed
run may change, checked against its checkpoint) share `_Run` and `RunState`.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import random
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from .algorithms import make_agent
from .checkpoint import CheckpointError, check_compatible, load_checkpoint, non_finite, save_checkpoint, space_from_spec, space_spec
from .config import CommonConfig, ConfigError, config_class, load_toml, make_config, resolve_config, saved_config, to_dict
from .evaluate import DeterministicPolicy
from . import pipeline
from .rollout import Collector, FinishedEpisode
from .runlog import RunLog, write_config_toml

RESUME_SEED_STRIDE = 7919
"""A resumed run reseeds with seed + RESUME_SEED_STRIDE * (1 + steps done): a fresh seed,
so that it does not replay the random streams of the run's start, and still deterministic."""

RECENT_EPISODES = 100  # `recent_return` (metrics.csv, the progress bar): the mean return of this many last episodes

LOSS_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl")
"""The logged scalars that must stay finite (else the run has diverged)."""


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


def usable_threads(wanted: int) -> int:
    """`torch_threads` capped at the cores this process may run on (more threads than cores
    only makes every thread wait: 1000 made training 100 times slower)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if wanted > cores:
        warnings.warn(f"config key 'torch_threads': {wanted} exceeds the {cores} cores available; using {cores}",
                      RuntimeWarning, stacklevel=3)
        return cores
    return wanted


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

    def policy(self) -> DeterministicPolicy:
        return DeterministicPolicy.from_agent(self.agent, self.env_id, self.env_kwargs)


@dataclass
class RunState:
    """Where a run stands: its seed and counters (saved in every checkpoint as
    `counters`), and, for a run to be continued, the agent's state and the env and
    spaces it was trained on. `train(..., resume_from=state)` continues it."""

    seed: int = 0
    steps: int = 0
    episodes: int = 0
    updates: int = 0
    train_seconds: float = 0.0
    agent: dict[str, Any] | None = None
    env_id: str = ""
    observation_space: gym.Space | None = None
    action_space: gym.Space | None = None

    @classmethod
    def from_checkpoint(cls, ckpt: dict[str, Any]) -> RunState:
        """The state saved in a checkpoint (a dict from `agents.load_checkpoint`)."""
        try:
            c = ckpt["counters"]
            return cls(seed=int(c.get("seed", 0)), steps=int(c["steps"]), episodes=int(c["episodes"]), updates=int(c["updates"]),
                       train_seconds=float(c["train_seconds"]), agent=ckpt["agent"], env_id=ckpt["env_id"],
                       observation_space=space_from_spec(ckpt["observation_space"]), action_space=space_from_spec(ckpt["action_space"]))
        except (KeyError, TypeError, ValueError) as err:
            raise CheckpointError(f"checkpoint counters or spaces are inconsistent: {type(err).__name__}: {err}") from None

    def counters(self) -> dict[str, Any]:
        return {"steps": self.steps, "episodes": self.episodes, "updates": self.updates,
                "train_seconds": float(self.train_seconds), "seed": self.seed}

    def run_seed(self) -> int:
        """The seed of this leg: the run's seed for a fresh run, a fresh one on resuming."""
        return self.seed if self.updates == 0 else self.seed + RESUME_SEED_STRIDE * (1 + self.steps)


@dataclass(frozen=True)
class Budget:
    """How long a run trains: until its `unit` counter ("steps" or "episodes") reaches
    `target`. The schedules (learning rate, clip range) span the whole run, from 0 to
    `target`, so a resumed run continues them where they stopped."""

    unit: str
    amount: int  # this leg's share: target minus the count at its start
    target: int

    @classmethod
    def for_run(cls, steps: int | None, episodes: int | None, state: RunState) -> Budget:
        if (steps is None) == (episodes is None):
            raise ConfigError("give exactly one budget: steps or episodes")
        unit, amount = ("steps", steps) if steps is not None else ("episodes", episodes)
        if amount <= 0:
            raise ConfigError("the budget must be positive")
        return cls(unit, amount, getattr(state, unit) + amount)

    def used(self, state: RunState) -> int:
        return getattr(state, self.unit)

    def spent(self, state: RunState) -> bool:
        return self.used(state) >= self.target

    def progress_remaining(self, state: RunState) -> float:
        return max(0.0, 1.0 - self.used(state) / self.target)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def train(env_id: str, algo: str, *, seed: int = 0, steps: int | None = None, episodes: int | None = None,
          out_dir: str | Path | None = None, config: CommonConfig | dict[str, Any] | None = None,
          config_file: str | Path | None = None, overrides: dict[str, Any] | None = None,
          env_kwargs: dict[str, Any] | None = None, progress: bool = True, tensorboard: bool = True,
          callback: Callable[[TrainState], bool | None] | None = None, callback_every: int = 10_000,
          collector: Collector | None = None, make_collector: Callable[..., Collector] | None = None,
          resume_from: RunState | None = None) -> TrainResult:
    """Train `algo` on the Gymnasium env `env_id` for `steps` env steps or `episodes` episodes.

    config: a config object or dict (else `config_file`, else the tuned preset for the env,
    else the defaults), then `overrides`. `callback(state)` runs every `callback_every` env
    steps; returning True stops training. `collector` replaces the vector-env collector;
    `make_collector(env_id, env_kwargs, num_envs, seed, vectorization)` makes the one to use
    (e.g. `agents.distributed.ray_collector_factory`), which train closes at the end.
    `resume_from` continues a run (its seed, counters and agent) for `steps` or `episodes` more;
    `seed` is then ignored."""
    state = dataclasses.replace(resume_from) if resume_from is not None else RunState(seed=seed)
    budget = Budget.for_run(steps, episodes, state)
    cfg = _resolve_train_config(algo, env_id, config, config_file, overrides)
    torch.set_num_threads(usable_threads(cfg.torch_threads))
    run = _Run(env_id, algo, cfg, dict(env_kwargs or {}), state, out_dir, collector, tensorboard, make_collector)
    bar = tqdm(total=budget.amount, unit="step" if budget.unit == "steps" else "ep", desc=f"{algo} {env_id}",
               dynamic_ncols=True, leave=True, disable=not progress)
    diverged = False
    try:
        run.loop(budget, bar, callback, callback_every)
    except DivergenceError:
        diverged = True
        raise
    finally:
        checkpoint = None if diverged else run.save()
        bar.close()
        run.close()
    return run.result(budget, checkpoint)


def resume(out_dir: str | Path, *, steps: int | None = None, episodes: int | None = None, progress: bool = True,
           tensorboard: bool = True, env_id: str | None = None, make_collector: Callable[..., Collector] | None = None,
           config: CommonConfig | None = None, callback: Callable[[TrainState], bool | None] | None = None,
           callback_every: int = 10_000) -> TrainResult:
    """Continue the run in `out_dir` (its checkpoint.pt, or a checkpoint file) for `steps` or
    `episodes` more, with the allowed edits of its config.toml (see `resumed_config`;
    `config` replaces them). `env_id` replaces the checkpoint's (e.g. the same id without a
    ``module:`` prefix, so that no module named in the file is imported)."""
    out = Path(out_dir)
    ckpt = load_checkpoint(out)
    run_dir = out if out.is_dir() else out.parent
    cfg = config if config is not None else resumed_config(ckpt, run_dir / "config.toml")[0]
    return train(env_id or ckpt["env_id"], ckpt["algo"], steps=steps, episodes=episodes, out_dir=run_dir, config=cfg,
                 env_kwargs=ckpt["env_kwargs"], progress=progress, tensorboard=tensorboard, make_collector=make_collector,
                 callback=callback, callback_every=callback_every, resume_from=RunState.from_checkpoint(ckpt))


def _resolve_train_config(algo: str, env_id: str, config, config_file, overrides) -> CommonConfig:
    if isinstance(config, CommonConfig):
        cfg = make_config(algo, overrides or {}, base=config) if overrides else config
    else:  # a dict config stands in for a config file: over the defaults resolved for the env
        values = config if isinstance(config, dict) else None
        cfg, _ = resolve_config(algo, env_id, config_file, overrides, values=values)
    if not isinstance(cfg, config_class(algo)):
        raise ConfigError(f"config of type {type(cfg).__name__} is not the config of algorithm {algo!r}")
    return cfg


def _make_collector(env_id: str, env_kwargs: dict[str, Any], cfg: CommonConfig, algo: str, seed: int,
                    make: Callable[..., Collector] | None = None) -> Collector:
    try:
        return pipeline.make_collector(env_id, env_kwargs, cfg, algo, seed, make)
    except Exception as err:
        if type(err).__module__.startswith("gymnasium") or isinstance(err, (ModuleNotFoundError, ImportError)):
            raise ConfigError(f"cannot make env {env_id!r}: {type(err).__name__}: {err}") from None
        raise


@dataclass
class _EpisodeHistory:
    """The episodes this leg of the run finished, for the TrainResult."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    end_steps: list[int] = field(default_factory=list)

    def add(self, episode: FinishedEpisode, step: int) -> None:
        self.returns.append(episode.ret)
        self.lengths.append(episode.length)
        self.end_steps.append(step)

    def drop_last(self, n: int) -> None:
        for values in (self.returns, self.lengths, self.end_steps):
            del values[len(values) - n:]

    def recent_mean(self) -> float | None:
        return float(np.mean(self.returns[-RECENT_EPISODES:])) if self.returns else None


class _Run:
    """One leg of a training run: the seeded collector and agent, the logs and the state."""

    def __init__(self, env_id: str, algo: str, cfg: CommonConfig, env_kwargs: dict[str, Any], state: RunState,
                 out_dir: str | Path | None, collector: Collector | None, tensorboard: bool,
                 make_collector: Callable[..., Collector] | None = None):
        self.env_id, self.algo, self.cfg, self.env_kwargs, self.state = env_id, algo, cfg, env_kwargs, state
        self.out = Path(out_dir) if out_dir is not None else None
        resuming = state.agent is not None
        seed_everything(state.run_seed())  # before the collector and the agent draw from torch / numpy
        self.owns_collector = collector is None
        self.collector = collector or _make_collector(env_id, env_kwargs, cfg, algo, state.run_seed(), make_collector)
        try:
            self.agent = make_agent(algo, cfg, self.collector.observation_space, self.collector.action_space)
            if resuming:
                check_compatible(state, self.collector, env_id)
                self.agent.load_state_dict(state.agent)
            self.collector.attach(self.agent)
        except BaseException:
            self.close_collector()
            raise
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            write_config_toml(self.out / "config.toml", algo, env_id, env_kwargs, state.seed, cfg)
        self.log = RunLog(self.out, tensorboard, append=resuming)
        self.history = _EpisodeHistory()

    def loop(self, budget: Budget, bar: tqdm, callback: Callable[[TrainState], bool | None] | None, callback_every: int) -> None:
        # What exists when the loop starts (envs, tracks, networks, the modules of torch, numba
        # and pymunk) lives as long as the run: frozen, the cyclic GC's full passes skip it
        # (about 0.25 s each, one per ~50k steps of the driving preset, more early on). Reference
        # counting still frees garbage; a cycle frozen here is collected after the run.
        gc.freeze()
        try:
            self._loop(budget, bar, callback, callback_every)
        finally:
            gc.unfreeze()

    def _loop(self, budget: Budget, bar: tqdm, callback: Callable[[TrainState], bool | None] | None, callback_every: int) -> None:
        state, agent = self.state, self.agent
        per_collect = agent.rollout_len * self.cfg.num_envs
        next_log, next_callback = state.steps + self.cfg.log_interval, state.steps + callback_every
        last_log = (state.train_seconds, state.steps)
        while True:
            t0 = time.perf_counter()
            rollout = self.collector.collect(agent.act, agent.rollout_len)
            state.steps += per_collect
            metrics = self._learn(rollout, budget.progress_remaining(state))
            state.updates += 1
            state.train_seconds += time.perf_counter() - t0
            self._record_episodes(rollout.episodes, bar if budget.unit == "episodes" else None)
            if budget.unit == "steps":
                bar.update(per_collect)
            if state.steps >= next_log:
                next_log = state.steps + self.cfg.log_interval
                self._log_metrics(metrics, last_log, bar)
                last_log = (state.train_seconds, state.steps)
            stop = budget.spent(state)
            if callback is not None and (state.steps >= next_callback or stop):
                next_callback = state.steps + callback_every
                stop |= bool(callback(TrainState(agent, self.env_id, self.env_kwargs, state.steps, state.episodes,
                                                 state.train_seconds, save_checkpoint=self.save)))
                gc.freeze()  # and what the callback made (an evaluation's tracks and envs)
            if stop:
                return

    def _learn(self, rollout, progress_remaining: float) -> dict[str, float]:
        try:
            return self.agent.learn(rollout, progress_remaining)
        except RuntimeError as err:  # torch refuses an optimiser step of overflowing size
            if "overflow" not in str(err):
                raise
            raise DivergenceError(f"training diverged at step {self.state.steps:,}: the optimiser step overflowed "
                                  f"({err}); nothing was saved; try a smaller learning rate") from None

    def _record_episodes(self, episodes: list[FinishedEpisode], bar: tqdm | None) -> None:
        state = self.state
        for episode in episodes:
            state.episodes += 1
            self.history.add(episode, state.steps)
            self.log.episode(state.episodes, state.steps, episode.ret, episode.length, state.train_seconds)
            if bar is not None:
                bar.update(1)

    def _log_metrics(self, metrics: dict[str, float], last_log: tuple[float, int], bar: tqdm) -> None:
        """A metrics.csv / TensorBoard row: the last update's scalars, or what the agent
        accumulated since the last row (the online agents), and the throughput since then.
        A DivergenceError once a loss or a weight is not finite."""
        state = self.state
        sps = (state.steps - last_log[1]) / max(state.train_seconds - last_log[0], 1e-9)
        metrics = {**metrics, **self.agent.flush_metrics()}
        row = {"step": state.steps, "episodes": state.episodes, "time": state.train_seconds, "sps": sps, **metrics}
        recent = self.history.recent_mean()
        if recent is not None:
            row["recent_return"] = recent
        self.log.metrics(row)
        check_finite(self.agent, metrics, state.steps)
        bar.set_postfix(sps=f"{sps:.0f}", ret=f"{recent:.1f}" if recent is not None else "-", refresh=False)

    def save(self, path: Path | None = None) -> Path | None:
        """A full, resumable checkpoint (to `path`, else to the run directory's checkpoint.pt)."""
        if path is None and self.out is None:
            return None
        col = self.collector
        return write_run_checkpoint(path or self.out / "checkpoint.pt", self.algo, self.env_id, self.env_kwargs, self.cfg,
                                    self.agent, self.state.counters(), col.describe())

    def result(self, budget: Budget, checkpoint: Path | None) -> TrainResult:
        state, history = self.state, self.history
        if budget.unit == "episodes" and state.episodes > budget.target:
            history.drop_last(state.episodes - budget.target)  # vector envs may finish extra episodes in the last rollout
        return TrainResult(history.returns, history.lengths, history.end_steps, state.steps, state.episodes,
                           state.train_seconds, checkpoint, self.out, to_dict(self.cfg))

    def close_collector(self) -> None:
        if self.owns_collector:
            self.collector.close()

    def close(self) -> None:
        self.log.close()
        self.close_collector()


def _compact(obj):
    """``obj`` with every tensor copied into storage of its own size."""
    if isinstance(obj, torch.Tensor):
        return obj.clone()
    if isinstance(obj, dict):
        return type(obj)((k, _compact(v)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return type(obj)(_compact(v) for v in obj)
    return obj


def write_run_checkpoint(path: str | Path, algo: str, env_id: str, env_kwargs: dict[str, Any], cfg: CommonConfig, agent,
                         counters: dict[str, Any], collector: dict[str, Any], with_critic: bool = True) -> Path:
    """A run's checkpoint in the format `load_checkpoint`, `RunState.from_checkpoint` and
    `--init-from` read, written atomically; a DivergenceError instead of a non-finite agent
    (never a NaN checkpoint over a good one). ``with_critic=False`` leaves the critic out (an
    imitation never trains it: half the file); a run started from it gets a fresh one."""
    check_finite(agent, {}, int(counters["steps"]))
    state = agent.state_dict()
    if not with_critic:
        state.pop("critic", None)
        # the networks' weights are views of one flat buffer (the fused optimiser's): copied out, only the
        # actor's are written
        state = _compact(state)
    return save_checkpoint(path, {
        "algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "config": to_dict(cfg),
        "observation_space": space_spec(agent.observation_space), "action_space": space_spec(agent.action_space),
        "agent": state, "counters": counters, "collector": collector,
    })


# Config keys a resumed run may change in its config.toml: those read afresh at every update (the
# rest shape the networks, the optimiser state or the envs, or are the algorithm: a new run).
RESUMABLE_KEYS = ("lr", "lr_actor", "lr_critic", "lr_schedule", "clip_eps", "clip_schedule", "ent_coef", "vf_coef",
                  "target_kl", "kl_lr_target", "n_epochs", "batch_size", "n_steps", "max_grad_norm", "gae_lambda", "gamma",
                  "sde_sample_freq", "norm_adv", "clip_vloss", "torch_threads", "log_interval", "vectorization", "collection",
                  "critic_warmup")


def resumed_config(ckpt: dict[str, Any], config_toml: str | Path) -> tuple[CommonConfig, dict[str, tuple[Any, Any]]]:
    """The config a resumed run goes on with: the checkpoint's, with the edits of the run's
    ``config.toml`` (validated as any config; only RESUMABLE_KEYS may change). Returns it and
    the changes (key -> (old, new)); a ConfigError names the file and what differs otherwise."""
    algo = ckpt["algo"]
    saved = saved_config(algo, ckpt["config"])
    path = Path(config_toml)
    if not path.exists():
        return saved, {}
    try:
        cfg = make_config(algo, load_toml(path), base=saved)
    except ConfigError as err:
        raise ConfigError(f"{path} (edited since the checkpoint): {err}") from None
    before, after = to_dict(saved), to_dict(cfg)
    changes = {k: (before[k], after[k]) for k in after if after[k] != before[k]}
    refused = [k for k in changes if k not in RESUMABLE_KEYS]
    if refused:
        what = "; ".join(f"{k} = {changes[k][1]!r} (the run was trained with {changes[k][0]!r})" for k in refused)
        raise ConfigError(f"{path} differs from the checkpoint where a resumed run cannot change: {what}. Restore "
                          f"{'it' if len(refused) == 1 else 'them'} or train a new run; a resumed run may change "
                          f"{', '.join(k for k in RESUMABLE_KEYS if k in after)}")
    return cfg, changes


__all__ = ["train", "resume", "resumed_config", "Budget", "RunState", "TrainResult", "TrainState", "CheckpointError",
           "DivergenceError"]
