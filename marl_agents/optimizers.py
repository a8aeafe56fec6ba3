"""The Q-network optimisers by name: ``sgd`` (the paper's) and ``adam``.

Each entry builds an optimiser from the parameters and the training config, so a run's ``optimizer=`` setting is the
only switch; ``lr`` and ``weight_decay`` apply to both, ``momentum`` to SGD only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch

from marl_agents.config import TrainConfig
from marl_agents.errors import ConfigError
from sim_env.registry import Registry

OptimizerFactory = Callable[[Iterable[torch.nn.Parameter], TrainConfig], torch.optim.Optimizer]

OPTIMIZERS: Registry[OptimizerFactory] = Registry("optimizer", error=ConfigError)
OPTIMIZERS.register(
    "sgd",  # the paper's: lr 0.01, momentum 0.9, weight decay 1e-4
    lambda params, c: torch.optim.SGD(params, lr=c.lr, momentum=c.momentum, weight_decay=c.weight_decay),
)
OPTIMIZERS.register(
    "adam",  # per-parameter step sizes: a small network's rare, large rewards move it as much as frequent small ones
    lambda params, c: torch.optim.Adam(params, lr=c.lr, weight_decay=c.weight_decay),
)
