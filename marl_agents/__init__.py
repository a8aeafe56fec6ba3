"""marl_agents: independent double-DQN over spatial action maps for the sim_env robots (TorchRL).

One Q-network, target network, replay buffer, optimizer and discount per robot type; fully convolutional networks
whose output is the spatial action map; macro-transitions stitched from the env's asynchronous decision events.

>>> from marl_agents import Trainer, train_config
>>> config = train_config("rescue_1-small_empty-base", network="fast")
>>> Trainer(config, "runs/rescue").train()  # doctest: +SKIP

Commands: ``marl-train``, ``marl-eval``, ``marl-enjoy`` (and ``python -m marl_agents.<train|evaluate|enjoy>``).
Names are imported on first use, so the commands' ``--help`` does not wait for PyTorch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "CheckpointError": "marl_agents.errors",
    "ConfigError": "marl_agents.errors",
    "InspectorError": "marl_agents.errors",
    "MarlAgentsError": "marl_agents.errors",
    "WorkerError": "marl_agents.errors",
    "TrainConfig": "marl_agents.config",
    "parse_overrides": "marl_agents.config",
    "schedule": "marl_agents.config",
    "train_config": "marl_agents.config",
    "TypeLearner": "marl_agents.learner",
    "NETWORKS": "marl_agents.networks",
    "build_network": "marl_agents.networks",
    "TeamPolicy": "marl_agents.policy",
    "MacroTransition": "marl_agents.transitions",
    "MacroTransitionStitcher": "marl_agents.transitions",
    "Trainer": "marl_agents.trainer",
    "TrainingInterrupted": "marl_agents.trainer",
}


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'marl_agents' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(_EXPORTS)


__all__ = sorted(_EXPORTS)
