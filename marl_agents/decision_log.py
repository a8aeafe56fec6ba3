"""The decision log: every decision's action and where each env worker's episodes started.

The env is deterministic per numerics platform, and worker ``k``'s episode ``e`` is seeded from ``(seed, k, e)``
(``marl_agents.env_runner``), so this log is enough to re-simulate any stretch of a run from an episode's start: the
replay buffers, the open transitions and the envs' current episodes are rebuilt from it on resume
(``marl_agents.kept_state``). It costs 4 bytes a decision (about 0.3 MB for a 164k-decision run, compressed).
"""

from __future__ import annotations

from array import array
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class EpisodeStart:
    """Worker ``worker`` took episode ``episode``'s first action at loop step ``step``; ``stored`` counts the
    transitions of each robot type stored by then (at steps up to ``step`` included)."""

    worker: int
    episode: int
    step: int
    stored: Mapping[str, int]


@dataclass(frozen=True)
class ReplayPlan:
    """What to re-simulate so that every transition stored after loop step ``threshold`` is generated again.

    ``first_index[kind]`` is the per-type index of the first transition stored after ``threshold``; ``starts[k]`` is
    the episode worker ``k`` replays from (its latest start at or before ``threshold``, or its first).
    """

    threshold: int
    first_index: Mapping[str, int]
    starts: Sequence[EpisodeStart]


class DecisionLog:
    """Actions by loop step, and episode starts, appended as the trainer goes."""

    def __init__(self) -> None:
        self.actions = array("i")
        self.starts: list[EpisodeStart] = []

    def __len__(self) -> int:
        return len(self.actions)

    def record_start(self, worker: int, episode: int, step: int, stored: Mapping[str, int]) -> None:
        self.starts.append(EpisodeStart(int(worker), int(episode), int(step), dict(stored)))

    def record_action(self, step: int, action: int) -> None:
        if step != len(self.actions):  # a gap or a repeat would shift every later decision of a replay
            raise ValueError(f"the decision log holds {len(self.actions)} actions; got one for step {step}")
        self.actions.append(int(action))

    def plan(self, stored: Mapping[str, int], capacity: int, workers: int) -> ReplayPlan:
        """The replay that regenerates the last ``min(stored[kind], capacity)`` transitions of every type."""
        if not self.starts:
            raise ValueError("the decision log has no episode start")
        first_needed = {kind: max(0, count - capacity) for kind, count in stored.items()}
        usable = [s for s in self.starts if all(s.stored.get(k, 0) <= first_needed[k] for k in first_needed)]
        threshold = max(usable, key=lambda s: s.step) if usable else min(self.starts, key=lambda s: s.step)
        starts = []
        for k in range(workers):
            own = [s for s in self.starts if s.worker == k]
            if not own:
                raise ValueError(f"the decision log has no episode start for env worker {k}")
            before = [s for s in own if s.step <= threshold.step]
            starts.append(max(before, key=lambda s: s.step) if before else min(own, key=lambda s: s.step))
        return ReplayPlan(threshold.step, dict(threshold.stored), starts)

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        kinds = sorted({k for s in self.starts for k in s.stored})
        return {
            "actions": torch.from_numpy(np.frombuffer(self.actions, dtype=np.int32).copy()),
            "kinds": kinds,
            # One row per episode start: worker, episode, step, then the stored counts in ``kinds`` order.
            "starts": torch.tensor([[s.worker, s.episode, s.step, *(s.stored.get(k, 0) for k in kinds)]
                                    for s in self.starts], dtype=torch.int64).reshape(-1, 3 + len(kinds)),
        }  # fmt: skip

    @classmethod
    def from_state_dict(cls, state: Mapping) -> DecisionLog:
        log = cls()
        log.actions = array("i", state["actions"].numpy().astype(np.int32).tobytes())
        kinds = list(state["kinds"])
        for row in state["starts"].tolist():
            log.record_start(row[0], row[1], row[2], dict(zip(kinds, row[3:], strict=True)))
        return log
