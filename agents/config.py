"""Typed configuration: one dataclass per algorithm, TOML loading, `key=value` overrides.

Every field carries its documentation in the ``doc`` entry of its metadata (shown by
``describe(cls)`` and by ``drivesim train --algo X --show-config``). Unknown keys and bad
values raise :class:`ConfigError` naming the key. Tuned presets live in
``agents/presets/{algo}-{env}.toml`` (``env`` is the Gymnasium id with any ``module:``
prefix dropped and ``/`` replaced by ``-``) and are picked when no config file is given.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

PRESET_DIR = Path(__file__).parent / "presets"


class ConfigError(ValueError):
    """A configuration key is unknown or its value is invalid."""


def _f(default: Any, doc: str, choices: tuple | None = None):
    meta = {"doc": doc}
    if choices is not None:
        meta["choices"] = choices
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda d=tuple(default): d, metadata=meta)
    return field(default=default, metadata=meta)


def _doc(cls: type, name: str) -> str:
    """The doc of ``cls``'s field ``name``: a subclass that changes its default adds why to it."""
    return cls.__dataclass_fields__[name].metadata["doc"]


def _choices(cls: type, name: str) -> tuple | None:
    return cls.__dataclass_fields__[name].metadata.get("choices")


@dataclass
class CommonConfig:
    """Fields shared by every algorithm. Each algorithm's config class carries its name, `algo`."""

    algo: ClassVar[str] = ""

    num_envs: int = _f(1, "Number of parallel environments (a Gymnasium vector env).")
    vectorization: str = _f("sync", "Vector env kind: 'sync' (one process), 'async' (one process per env) or 'auto' (the env id's own batched vector env where it registers a same-step one, e.g. drivesim/MultiCar-v0: num_envs cars of one world feeding one shared policy; else 'sync').", ("sync", "async", "auto"))
    gamma: float = _f(0.99, "Discount factor.")
    hidden_sizes: tuple[int, ...] = _f((64, 64), "Hidden layer widths of the actor and of the critic (separate networks).")
    activation: str = _f("tanh", "Hidden activation.", ("tanh", "relu"))
    ortho_init: bool = _f(True, "Orthogonal initialisation (gain sqrt(2) hidden, 0.01 policy head, 1 value head).")
    normalize_obs: bool = _f(True, "Normalise observations by a running mean/std (saved in checkpoints).")
    normalize_reward: bool = _f(False, "Scale rewards by the running std of the discounted return (as SB3's VecNormalize).")
    clip_obs: float = _f(10.0, "Clip normalised observations to [-clip_obs, clip_obs].")
    obs_norm_min_std: float = _f(0.0, "Normalise by at least this std (0: none): a sparse reading (almost always 0, e.g. drivesim's closing speed of a ray that seldom meets a car) has a tiny running std, and divided by it every non-zero value would be clipped to its sign.")
    exploration: str = _f("gaussian", "Continuous actions only (a discrete action space ignores it): 'gaussian' (white noise, state-independent std) or 'gsde' (generalised state-dependent exploration, Raffin et al. 2022: noise = latent(s) @ W, W ~ N(0, exp(log_std)^2) redrawn every sde_sample_freq steps, so the noise is time-correlated and scales with the state's features).", ("gaussian", "gsde"))
    log_std_init: float = _f(0.0, "Continuous actions: initial log std (of the action noise, or of the gSDE weight noise).")
    sde_sample_freq: int = _f(-1, "gSDE: redraw the noise matrix W every this many steps, and at the start of each episode; -1 = only at the start of each episode.")
    max_grad_norm: float = _f(0.5, "Clip the global gradient norm to this value (<= 0 disables).")
    adam_eps: float = _f(1e-5, "Adam epsilon.")
    torch_threads: int = _f(1, "torch.set_num_threads in the training process (small nets are fastest single-threaded).")
    log_interval: int = _f(1000, "Log training scalars at most every this many env steps.")

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            choices = f.metadata.get("choices")
            if choices is not None and value not in choices:
                raise ConfigError(f"config key '{f.name}': {value!r} is not one of {', '.join(map(repr, choices))}")
        positive = ["num_envs", "gamma", "torch_threads", "log_interval", "clip_obs"]
        for name in positive:
            if hasattr(self, name) and not getattr(self, name) > 0:
                raise ConfigError(f"config key '{name}': must be > 0, got {getattr(self, name)!r}")
        if not (self.obs_norm_min_std >= 0.0 and math.isfinite(self.obs_norm_min_std)):
            raise ConfigError(f"config key 'obs_norm_min_std': must be a number >= 0, got {self.obs_norm_min_std!r}")
        if not self.gamma <= 1.0:
            raise ConfigError(f"config key 'gamma': must be in (0, 1], got {self.gamma!r}")
        if not self.hidden_sizes or any(h <= 0 for h in self.hidden_sizes):
            raise ConfigError(f"config key 'hidden_sizes': must be a non-empty list of positive ints, got {list(self.hidden_sizes)!r}")
        if self.sde_sample_freq == 0 or self.sde_sample_freq < -1:
            raise ConfigError(f"config key 'sde_sample_freq': must be -1 or >= 1, got {self.sde_sample_freq!r}")


@dataclass
class ACConfig(CommonConfig):
    """Vanilla actor-critic (eq. 16-17): one update per env step, SARSA action-value critic."""

    algo: ClassVar[str] = "ac"

    max_grad_norm: float = _f(0.0, "Clip the gradient norm of each network to this value (<= 0 disables; eq. 16-17 have no clipping).")
    lr_actor: float = _f(1e-3, "Actor learning rate alpha (Adam).")
    lr_critic: float = _f(5e-3, "Critic learning rate beta (Adam).")
    lr_schedule: str = _f("constant", "Learning-rate schedule over the budget.", ("constant", "linear"))
    multiplier: str = _f("q", "What multiplies grad log pi: 'q' = q_w(s,a) as in eq. 16, 'q-v' = q_w(s,a) - E_pi q_w(s,.) (a baseline).", ("q", "q-v"))
    ent_coef: float = _f(0.0, "Entropy bonus coefficient.")

    def validate(self) -> None:
        super().validate()
        for name in ("lr_actor", "lr_critic"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"config key '{name}': must be > 0, got {getattr(self, name)!r}")


@dataclass
class HybridOnlineConfig(ACConfig):
    """Hybrid eq. 21 read online (section 4.1): one update per step, theta_old one update behind."""

    algo: ClassVar[str] = "hybrid-online"

    clip_eps: float = _f(0.2, "Clip range eps of the ratio pi_theta / pi_theta_old.")

    def validate(self) -> None:
        super().validate()
        if not 0 < self.clip_eps < 1:
            raise ConfigError(f"config key 'clip_eps': must be in (0, 1), got {self.clip_eps!r}")


@dataclass
class BatchedConfig(CommonConfig):
    """Fields shared by the rollout-based algorithms (hybrid, ppo)."""

    num_envs: int = _f(8, "Number of parallel environments (a Gymnasium vector env).")
    normalize_reward: bool = _f(True, "Scale rewards by the running std of the discounted return (as SB3's VecNormalize). On by default for the rollout algorithms: without it the critic of an env whose returns are in the hundreds (Pendulum, MountainCar, Acrobot) never fits at the default lr (explained variance 0.00 vs 0.74-0.95 with it; bench/RESULTS.md, 'Defaults').")
    n_steps: int = _f(256, "Steps per env per rollout (rollout size = n_steps * num_envs). 256 x 8 envs = 2,048, SB3's rollout size: against 128, it made LunarLander-v3 and LunarLanderContinuous-v3 at 1M steps and CartPole-v1's training return better and left Pendulum-v1 and MountainCarContinuous-v0 level (bench/RESULTS.md, 'the zoo's budgets').")
    n_epochs: int = _f(10, "Passes over each rollout.")
    batch_size: int = _f(256, "Minibatch size (samples per gradient step).")
    lr: float = _f(3e-4, "Adam learning rate (actor and critic).")
    lr_schedule: str = _f("linear", "Learning-rate schedule over the budget: 'constant' or 'linear' (to 0).", ("constant", "linear"))
    gae_lambda: float = _f(0.95, "GAE lambda (state-value critic).")
    clip_eps: float = _f(0.2, "Clip range eps of the policy ratio.")
    clip_schedule: str = _f("constant", "Clip-range schedule: 'constant' or 'linear' (to 0).", ("constant", "linear"))
    ent_coef: float = _f(0.0, "Entropy bonus coefficient.")
    vf_coef: float = _f(0.5, "Critic loss coefficient.")
    target_kl: float = _f(0.0, "Stop the epochs of an update early when approx KL exceeds this (0 disables).")
    kl_lr_target: float = _f(0.0, "Adapt the learning rate to the policy's step size (0 disables): after an update whose mean approx KL exceeded twice this, the lr (as lr_schedule gives it) is scaled by 1/1.5 from the next update on; after one below half of it, by 1.5, never above the schedule's own lr. The scale is saved in checkpoints.")
    critic_warmup: int = _f(0, "Updates at the start of a run (of each train, resume or --init-from leg) that train the critic only: for a run that starts from an actor fitted elsewhere (agents/imitation.py), so that its first policy steps follow a critic that has seen its returns, not an untrained one's noise.")
    collection: str = _f("sequential", "'sequential': collect a rollout, then learn from it. 'overlapped': a collector process collects the next rollout with the policy before this update while this process learns (both cores; one rollout of policy lag, the ratios against the policy that collected; reproducible too, but another run than 'sequential'; it pays only with an idle second core); local collectors only (see agents/pipeline.py).", ("sequential", "overlapped"))

    def validate(self) -> None:
        super().validate()
        for name in ("n_steps", "n_epochs", "batch_size", "lr"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"config key '{name}': must be > 0, got {getattr(self, name)!r}")
        if self.critic_warmup < 0:
            raise ConfigError(f"config key 'critic_warmup': must be >= 0, got {self.critic_warmup!r}")
        if not 0 <= self.gae_lambda <= 1:
            raise ConfigError(f"config key 'gae_lambda': must be in [0, 1], got {self.gae_lambda!r}")
        if not 0 < self.clip_eps < 1:
            raise ConfigError(f"config key 'clip_eps': must be in (0, 1), got {self.clip_eps!r}")
        for name in ("target_kl", "kl_lr_target"):
            if getattr(self, name) < 0:
                raise ConfigError(f"config key '{name}': must be >= 0 (0 disables), got {getattr(self, name)!r}")
        if self.batch_size > self.n_steps * self.num_envs:
            raise ConfigError(f"config key 'batch_size': {self.batch_size} exceeds the rollout size n_steps * num_envs = {self.n_steps * self.num_envs}")


@dataclass
class HybridConfig(BatchedConfig):
    """Hybrid eq. 21 batched: rollouts, several epochs of shuffled minibatches against the rollout policy."""

    algo: ClassVar[str] = "hybrid"

    critic: str = _f("v", "'q' = action-value critic learned by SARSA TD(0) as in the paper; 'v' = state-value critic with GAE.", ("q", "v"))
    multiplier: str = _f("normalized", "What multiplies log clip(rho): 'q' = the action value (q_w(s,a), or the GAE return with critic 'v') as in eq. 21; 'q-v' = that minus V(s); 'normalized' = (q - V) normalised per minibatch.", ("q", "q-v", "normalized"))
    skip_uninformative: bool = _f(True, "The collapse guard: a rollout in which every reward is the same and no episode terminated (only time limits: MountainCar-v0 or Acrobot-v1 before the goal is first reached, CartPole-v1 once every episode lasts) trains the critic only, not the actor. Its returns are all equal, so its advantages are only the critic's noise, which the normalised multiplier blows up to full-size steps, and eq. 21 has no term pulling the policy back (PPO's min has): measured, the policy's entropy random-walks down (1.10 -> 0.76 in 100k steps of a constant-reward env; PPO's stays at 0.95-1.0).")
    explore_before_signal: bool = _f(True, "With skip_uninformative: the guard engages only from the run's first rollout with a signal on. Before it the policy has learnt nothing for the noise steps to destroy, and their drift is the only exploration a sparse-reward env gets: on MountainCar-v0 a uniform random policy never reaches the flag in 200 steps, the drifting one does (bench/RESULTS.md: -200 with the guard from the start through 1M steps; solved without it). Once a rollout has had a signal (an episode ended, or the rewards differed), every uninformative rollout after it trains the critic only.")
    kl_lr_target: float = _f(0.01, _doc(BatchedConfig, "kl_lr_target") + " On by default for the hybrid: eq. 21 drops a sample once its ratio leaves the clip range and has no term pulling an overshooting policy back (PPO's min has), and at a fixed lr its updates on LunarLanderContinuous-v3 reached approx KL 0.05-0.23; with the lr following a target of 0.01 the worst of 5 seeds at 1M steps went from 1 to 96 (last 10 % return) and their mean from 95 to 127 (bench/RESULTS.md, 'a step size that follows the KL').")
    exploration: str = _f("gsde", _doc(CommonConfig, "exploration") + " gSDE by default for the hybrid, with log_std_init = -1 and W redrawn every 32 steps: its white noise's std stays high under eq. 21 at the step size kl_lr_target allows (0.77 at the end of 1M steps of LunarLanderContinuous-v3, where SB3 PPO's falls to 0.25), so its training return stayed 67 points below SB3 PPO's there; with gSDE it is above it on 3 of 3 seeds (220.8 against 204.9), and Pendulum-v1 and MountainCarContinuous-v0 stay above SB3 PPO too. The cost: MountainCarContinuous-v0 finds the flag on 2 seeds of 3 at 20k steps, where white noise of std 1 found it on all 3 (bench/RESULTS.md, 'gSDE as the hybrid's default'); '--set exploration=gaussian --set log_std_init=0' gives the white noise back.",
                          _choices(CommonConfig, "exploration"))
    log_std_init: float = _f(-1.0, _doc(CommonConfig, "log_std_init") + " -1 by default for the hybrid (with gSDE: an action std of about 0.4 at the start): at 0 one of 3 LunarLanderContinuous-v3 seeds never learnt to land (W every 32 steps); at -2 Pendulum-v1 stayed below SB3 PPO however W was timed, and MountainCarContinuous-v0 found the flag on 1 seed of 3 (too little noise for the swing-up or the hill).")
    sde_sample_freq: int = _f(32, _doc(CommonConfig, "sde_sample_freq") + " 32 by default for the hybrid: W held for a whole episode left a persistent bias in each training episode (LunarLanderContinuous-v3's training return 203 against 239 at lr 1e-3) and cost Pendulum-v1 its swing-up; every 4 to 16 steps the noise is too nearly white to carry MountainCarContinuous-v0 up the hill.")
    lr_schedule: str = _f("constant", _doc(BatchedConfig, "lr_schedule") + " Constant by default for the hybrid, whose kl_lr_target already shrinks the lr where the steps grow too large: on LunarLanderContinuous-v3 the two are level over 4 seeds with it (last 10 % / eval 136.5 / 185.4 constant, 135.0 / 182.1 linear; bench/RESULTS.md, 'a step size that follows the KL'), and a run's steps then stay as large at its end as the KL allows.",
                          _choices(BatchedConfig, "lr_schedule"))



@dataclass
class PPOConfig(BatchedConfig):
    """PPO-clip with GAE (Schulman et al. 2017), as CleanRL / SB3 implement it."""

    algo: ClassVar[str] = "ppo"

    norm_adv: bool = _f(True, "Normalise advantages per minibatch.")
    clip_vloss: bool = _f(False, "Clip the value loss around the rollout's value predictions (CleanRL's default is on, SB3's off).")


CONFIG_CLASSES: dict[str, type[CommonConfig]] = {cls.algo: cls for cls in (ACConfig, HybridOnlineConfig, HybridConfig, PPOConfig)}
ALGORITHMS: tuple[str, ...] = tuple(CONFIG_CLASSES)
"""The algorithm names, the one list (exported as `agents.ALGORITHMS`)."""
ONLINE_ALGORITHMS: tuple[str, ...] = tuple(a for a, cls in CONFIG_CLASSES.items() if issubclass(cls, ACConfig))
"""The algorithms that update once per env step (the slow ones per sample)."""


ADDED_KEYS: dict[str, Any] = {"skip_uninformative": False, "explore_before_signal": False, "kl_lr_target": 0.0}
"""Keys added after checkpoints were already being saved, with the value that reproduces how
such a checkpoint trained (a resumed or --init-from run goes on as it was)."""


def saved_config(algo: str, saved: dict[str, Any]) -> CommonConfig:
    """The config saved in a checkpoint, a key it predates taking its ADDED_KEYS value."""
    known = {f.name for f in dataclasses.fields(config_class(algo))}
    return make_config(algo, {**{k: v for k, v in ADDED_KEYS.items() if k in known}, **saved})


def config_class(algo: str) -> type[CommonConfig]:
    try:
        return CONFIG_CLASSES[algo]
    except KeyError:
        raise ConfigError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}") from None


def _coerce(cls: type, name: str, value: Any) -> Any:
    hints = typing.get_type_hints(cls)
    kind = hints[name]
    bad = ConfigError(f"config key '{name}': expected {getattr(kind, '__name__', str(kind))}, got {value!r}")
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise bad
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise bad
        return int(value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if not math.isfinite(value):  # NaN or infinity anywhere in a config is nonsense
            raise ConfigError(f"config key '{name}': must be a finite number, got {value!r}")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise bad
        return value
    if typing.get_origin(kind) is tuple:
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            raise ConfigError(f"config key '{name}': expected a list of ints, got {value!r}")
        return tuple(value)
    raise bad  # pragma: no cover


def make_config(algo: str, values: dict[str, Any] | None = None, base: CommonConfig | None = None) -> CommonConfig:
    """Build and validate the config of `algo` from `values` (over `base`, or the defaults)."""
    cls = config_class(algo)
    values = dict(values or {})
    known = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise ConfigError(f"unknown config key '{key}' for algorithm {algo!r} (known: {', '.join(sorted(known))})")
    current = dataclasses.asdict(base) if base is not None else {}
    current = {k: v for k, v in current.items() if k in known}
    current.update({k: _coerce(cls, k, v) for k, v in values.items()})
    cfg = cls(**current)
    cfg.validate()
    return cfg


def parse_overrides(pairs: list[str] | None) -> dict[str, Any]:
    """Parse `key=value` strings; values are read as TOML (so 0.1, true, [64, 64]), else as strings."""
    out: dict[str, Any] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"override {pair!r} is not of the form key=value")
        key, raw = pair.split("=", 1)
        key = key.strip()
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out[key] = value
    return out


def load_toml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} not found") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {str(path)!r} is a directory; give a TOML file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"config file {str(path)!r} is not UTF-8 text (byte {err.start}: {err.reason})") from None
    except OSError as err:
        raise ConfigError(f"config file {str(path)!r} cannot be read: {err.strerror or err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {err}") from None
    for key, value in data.items():
        if isinstance(value, dict):
            raise ConfigError(f"config file {str(path)!r}: unexpected table [{key}] (configs are flat key = value)")
    return data


def env_slug(env_id: str) -> str:
    """'drivesim:drivesim/Track-v0' -> 'drivesim-Track-v0' (the preset file name part)."""
    return env_id.split(":", 1)[-1].replace("/", "-")


def preset_path(algo: str, env_id: str) -> Path | None:
    path = PRESET_DIR / f"{algo}-{env_slug(env_id)}.toml"
    return path if path.is_file() else None


def resolve_config(algo: str, env_id: str, config_file: str | Path | None = None, overrides: dict[str, Any] | None = None,
                   **options: Any) -> tuple[CommonConfig, str]:
    """Defaults <- (config file, or else the preset for env_id if any) <- overrides. Returns the
    config and a short description of where it came from; `options` are those of
    `agents.defaults.resolve` (use_preset, values), which also gives each key's origin."""
    from .defaults import resolve

    cfg, source, _ = resolve(algo, env_id, config_file, overrides, **options)
    return cfg, source


def to_dict(cfg: CommonConfig) -> dict[str, Any]:
    d = dataclasses.asdict(cfg)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def describe(cls: type[CommonConfig]) -> str:
    lines = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        lines.append(f"{f.name} = {default!r}\n    {f.metadata.get('doc', '')}")
    return "\n".join(lines)
