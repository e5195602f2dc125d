"""drivesim agents: the seed paper's hybrid actor-critic/PPO agent (eq. 21), read online
(`hybrid-online`) and batched (`hybrid`), with its two baselines, vanilla actor-critic
(`ac`) and PPO-clip (`ppo`), on PyTorch.

    import agents
    result = agents.train("CartPole-v1", "hybrid", seed=0, steps=100_000, out_dir="runs/cp")
    policy = agents.load_policy("runs/cp/checkpoint.pt")   # policy(obs) -> action
    returns = agents.evaluate(policy, episodes=100)

Envs are chosen by Gymnasium id only; this package never imports drivesim or scenarios.
"""

from .checkpoint import CheckpointError, check_compatible, load_checkpoint
from .config import ALGORITHMS, ConfigError, make_config, resolve_config
from .evaluate import DeterministicPolicy, MeanPolicy, evaluate, load_policy
from .train import Budget, DivergenceError, RunState, TrainResult, TrainState, resume, resumed_config, train

__all__ = ["ALGORITHMS", "Budget", "CheckpointError", "ConfigError", "DeterministicPolicy", "DivergenceError", "MeanPolicy", "RunState",
           "TrainResult", "TrainState", "check_compatible", "evaluate", "load_checkpoint", "load_policy", "make_config",
           "resolve_config", "resume", "resumed_config", "train"]
