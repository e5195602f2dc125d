"""The four algorithms; `make_agent(algo, cfg, observation_space, action_space)`."""

from __future__ import annotations

from ..config import config_class
from .base import Agent
from .batched import BatchedAgent, HybridAgent, PPOAgent
from .online import ACAgent, HybridOnlineAgent, OnlineAgent

# each agent class names its config class, which carries the algorithm's name (in ALGORITHMS' order)
AGENT_CLASSES: dict[str, type[Agent]] = {cls.config_class.algo: cls for cls in (ACAgent, HybridOnlineAgent, HybridAgent, PPOAgent)}


def make_agent(algo: str, cfg, observation_space, action_space) -> Agent:
    config_class(algo)  # an unknown name is a ConfigError listing ALGORITHMS
    return AGENT_CLASSES[algo](cfg, observation_space, action_space)


__all__ = ["AGENT_CLASSES", "Agent", "make_agent", "BatchedAgent", "OnlineAgent", "ACAgent", "HybridOnlineAgent", "HybridAgent", "PPOAgent"]
