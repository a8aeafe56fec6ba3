"""The paper's exploration schedule and intention-source switch (pure functions of the timestep)."""

from __future__ import annotations

from marl_agents.config import TrainConfig


def epsilon(step: int, config: TrainConfig) -> float:
    """Epsilon at env step ``step``: 1 during warm-up, then linear to ``final_epsilon`` over the first fraction.

    ``1 - (1 - final) * min(1, max(0, step - warmup) / (fraction * budget))`` (docs/behaviour.md#learner).
    """
    decay = config.exploration_fraction * config.total_decisions
    progress = 1.0 if decay <= 0 else min(1.0, max(0, step - config.warmup_decisions) / decay)
    return 1.0 - (1.0 - config.final_epsilon) * progress


def in_warmup(step: int, config: TrainConfig) -> bool:
    """Whether ``step`` is in the random warm-up that precedes the budget (no updates yet)."""
    return step < config.warmup_decisions


def acts_on_ground_truth_intention(step: int, config: TrainConfig) -> bool:
    """Predicted-intention runs act on the env's ground-truth map for the first 9/10 of training.

    See docs/behaviour.md#predicted-intention.
    """
    return max(0, step - config.warmup_decisions) / config.total_decisions <= config.predicted_intention_fraction
