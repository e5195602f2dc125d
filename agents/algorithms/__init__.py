"""The four algorithms; `make_agent(algo, cfg, observation_space, action_space)`."""

from __future__ import annotations

from ..config import ConfigError
from .base import Agent
from .batched import HybridAgent, PPOAgent
from .online import ACAgent, HybridOnlineAgent

AGENT_CLASSES: dict[str, type[Agent]] = {
    "ac": ACAgent,
    "hybrid-online": HybridOnlineAgent,
    "hybrid": HybridAgent,
    "ppo": PPOAgent,
}


def make_agent(algo: str, cfg, observation_space, action_space) -> Agent:
    try:
        cls = AGENT_CLASSES[algo]
    except KeyError:
        raise ConfigError(f"unknown algorithm {algo!r}; choose one of {', '.join(AGENT_CLASSES)}") from None
    return cls(cfg, observation_space, action_space)


__all__ = ["AGENT_CLASSES", "Agent", "make_agent", "ACAgent", "HybridOnlineAgent", "HybridAgent", "PPOAgent"]
