"""The macro-transition rule shared by the adapters, on plain arrays: only agents that acted get transitions.

In this env one agent decides per step; the others' actions are ignored. A learner that stores a transition for every
agent at every step trains on actions that never happened. ``SlotStitcher`` keeps one open transition per slot
(an agent, or an (env, agent) pair of a vector env): it opens when the slot is ready and acts, adds the slot's rewards
while it executes, and closes at the slot's next decision or at the episode's end with

``(observation at the decision, action, reward summed until the next decision, next observation, terminated,
truncated, duration)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_env.errors import InvalidArgumentError


@dataclass
class ClosedTransitions:
    """Macro-transitions closed at one step, as arrays with one row per transition."""

    slot: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    observation: list[np.ndarray] = field(default_factory=list)
    action: list[int] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    next_observation: list[np.ndarray] = field(default_factory=list)
    terminated: list[bool] = field(default_factory=list)
    truncated: list[bool] = field(default_factory=list)
    duration: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.action)


@dataclass
class _Open:
    observation: np.ndarray
    action: int
    reward: float = 0.0


class SlotStitcher:
    """Per-slot macro-transitions from lock-step batches of (ready, observation, action, reward, done) per slot.

    ``bootstrap_truncation=False`` (the paper's choice) makes a truncated episode's last transitions terminal.
    """

    def __init__(self, n_slots: int, bootstrap_truncation: bool = False):
        if n_slots < 1:
            raise InvalidArgumentError(f"n_slots must be a positive integer, got {n_slots!r}")
        self.n_slots = n_slots
        self.bootstrap_truncation = bootstrap_truncation
        self._open: dict[int, _Open] = {}

    def reset(self) -> None:
        self._open.clear()

    @property
    def open_slots(self) -> tuple[int, ...]:
        return tuple(sorted(self._open))

    def step(
        self,
        ready: np.ndarray,
        observation: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_ready: np.ndarray,
        next_observation: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        duration: np.ndarray,
    ) -> ClosedTransitions:
        """One lock-step of every slot: ``ready``/``observation``/``action`` before the step, the rest after it.

        ``duration``: each slot's ticks since its previous decision, after the step. ``terminated``/``truncated``
        per slot; a slot whose episode ended closes its open transition (and a new episode starts for it).
        """
        ready, next_ready = np.asarray(ready, bool), np.asarray(next_ready, bool)
        terminated, truncated = np.asarray(terminated, bool), np.asarray(truncated, bool)
        for name, value in (("ready", ready), ("next_ready", next_ready), ("terminated", terminated),
                            ("truncated", truncated)):  # fmt: skip
            if value.shape != (self.n_slots,):
                raise InvalidArgumentError(f"{name} must have shape ({self.n_slots},), got {value.shape}")
        for slot in np.flatnonzero(ready):
            if int(slot) in self._open:
                raise InvalidArgumentError(f"slot {slot} is ready again before its open transition closed "
                                           "(a step of this slot was skipped or fed twice)")  # fmt: skip
            self._open[int(slot)] = _Open(np.array(observation[slot]), int(action[slot]))
        out = ClosedTransitions()
        slots = []
        for slot in sorted(self._open):
            pending = self._open[slot]
            pending.reward += float(reward[slot])
            ended = bool(terminated[slot] or truncated[slot])
            if not (ended or next_ready[slot]):
                continue
            del self._open[slot]
            cut = bool(truncated[slot]) and not bool(terminated[slot])
            slots.append(slot)
            out.observation.append(pending.observation)
            out.action.append(pending.action)
            out.reward.append(pending.reward)
            out.next_observation.append(np.array(next_observation[slot]))
            out.terminated.append(bool(terminated[slot]) or (cut and not self.bootstrap_truncation))
            out.truncated.append(cut)
            out.duration.append(int(duration[slot]))
        out.slot = np.asarray(slots, np.int64)
        return out
