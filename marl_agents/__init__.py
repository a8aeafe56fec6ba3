"""marl_agents: independent double-DQN over spatial action maps for the sim_env robots (TorchRL).

One Q-network, target network, replay buffer, optimizer and discount per robot type; fully convolutional networks
whose output is the spatial action map; macro-transitions stitched from the env's asynchronous decision events.

>>> from marl_agents import Trainer, train_config
>>> config = train_config("rescue_1-small_empty-base", network="fast")
>>> Trainer(config, "runs/rescue").train()  # doctest: +SKIP

Commands: ``marl-train``, ``marl-eval``, ``marl-enjoy`` (and ``python -m marl_agents.<train|evaluate|enjoy>``).
"""

from marl_agents.checkpoint import CheckpointError
from marl_agents.config import ConfigError, TrainConfig, parse_overrides, schedule, train_config
from marl_agents.learner import TypeLearner
from marl_agents.networks import NETWORKS, build_network
from marl_agents.policy import TeamPolicy
from marl_agents.transitions import MacroTransition, MacroTransitionStitcher


def __getattr__(name: str):
    # Lazy, so that `python -m marl_agents.train` does not import its own module twice.
    if name == "Trainer":
        from marl_agents.train import Trainer

        return Trainer
    raise AttributeError(f"module 'marl_agents' has no attribute {name!r}")


__all__ = [
    "NETWORKS",
    "CheckpointError",
    "ConfigError",
    "MacroTransition",
    "MacroTransitionStitcher",
    "TeamPolicy",
    "TrainConfig",
    "Trainer",
    "TypeLearner",
    "build_network",
    "parse_overrides",
    "schedule",
    "train_config",
]
