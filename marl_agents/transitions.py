"""Macro-transitions from the env's decision events.

The env steps one decision event at a time; an agent's action lasts until its next decision, and what it earns in
between (other agents' turns included) is delivered then. ``MacroTransitionStitcher`` keeps each agent's open
transition (state, action) and closes it at the agent's next decision or at episode end:

``(state at a decision, action, reward summed until the next decision, next state, terminated, truncated, duration)``
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MacroTransition:
    agent: str
    state: np.ndarray
    action: int
    reward: float
    next_state: np.ndarray
    terminated: bool  # no bootstrap from next_state
    truncated: bool  # the episode was cut (inactivity cutoff or max_cycles)
    duration: int  # simulated ticks from the decision to the next one (or to the episode's end)


@dataclass
class _Open:
    state: np.ndarray
    action: int
    reward: float = 0.0


class MacroTransitionStitcher:
    """Turns one env's step results into per-agent macro-transitions.

    Call ``opened`` after choosing an agent's action and ``step`` with every env step's result. With
    ``bootstrap_truncation=False`` (the reference's behaviour) a truncated episode's last transitions are terminal;
    with ``True`` they bootstrap from the final state.
    """

    def __init__(self, bootstrap_truncation: bool = False):
        self.bootstrap_truncation = bootstrap_truncation
        self._open: dict[str, _Open] = {}

    def reset(self) -> None:
        self._open.clear()

    def opened(self, agent: str, state: np.ndarray, action: int) -> None:
        if agent in self._open:
            raise RuntimeError(f"{agent} already has an open transition; it acts again only at its next decision")
        self._open[agent] = _Open(state, int(action))

    def step(
        self,
        rewards: Mapping[str, float],
        terminations: Mapping[str, bool],
        truncations: Mapping[str, bool],
        infos: Mapping[str, Mapping],
        state_of: Callable[[str], np.ndarray],
    ) -> list[MacroTransition]:
        """Add this step's rewards; close the transitions of the agent now ready, or of everyone at episode end."""
        for agent, pending in self._open.items():
            pending.reward += float(rewards.get(agent, 0.0))
        terminated = any(terminations.values())
        truncated = any(truncations.values()) and not terminated
        closing = list(self._open) if terminated or truncated else [a for a in self._open if infos[a]["ready"]]
        out = []
        for agent in closing:
            pending = self._open.pop(agent)
            out.append(
                MacroTransition(
                    agent=agent,
                    state=pending.state,
                    action=pending.action,
                    reward=pending.reward,
                    next_state=state_of(agent),
                    terminated=terminated or (truncated and not self.bootstrap_truncation),
                    truncated=truncated,
                    duration=int(infos[agent]["duration"]),
                )
            )
        return out

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {a: {"state": p.state, "action": p.action, "reward": p.reward} for a, p in self._open.items()}

    def load_state_dict(self, state: Mapping) -> None:
        self._open = {a: _Open(np.asarray(v["state"]), int(v["action"]), float(v["reward"])) for a, v in state.items()}
