"""One env of a training run: its episode counter, seeds and action log (shared by every kind of env worker).

Every worker seeds episode e from ``(seed, worker, e)`` and logs the episode's actions; a checkpoint keeps that log
and a resume replays it on a fresh env (the simulator is deterministic), so training resumes exactly mid-episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class StepResult:
    """What the learner needs of one env step (or of a reset: no rewards, ``done`` False)."""

    observations: dict[str, np.ndarray]
    rewards: dict[str, float]
    terminations: dict[str, bool]
    truncations: dict[str, bool]
    infos: dict[str, dict]
    # When the step ended an episode, the worker has already reset; these are the new episode's first results.
    next_episode: StepResult | None = None
    episode: int = 0

    @property
    def done(self) -> bool:
        return any(self.terminations.values()) or any(self.truncations.values())

    @property
    def ready_agent(self) -> str | None:
        return next((a for a, info in self.infos.items() if info["ready"]), None)


def episode_seed(seed: int, worker: int, episode: int) -> int:
    return int(np.random.SeedSequence([seed, worker, episode]).generate_state(1)[0])


@dataclass
class EnvRunner:
    """One env, its episode counter and the current episode's action log."""

    env_kwargs: dict[str, Any]
    seed: int
    worker: int
    episode: int = 0
    actions: list[dict[str, int]] = field(default_factory=list)
    # The episode that just ended, until the new one's first action: a snapshot then replays it, so a resume sees
    # the episode-ending step (and its transitions), not just the new episode's reset.
    finished: dict | None = None

    def __post_init__(self) -> None:
        import sim_env

        kwargs = dict(self.env_kwargs)
        experiment = kwargs.pop("experiment")
        self.env = sim_env.parallel_env(experiment, **kwargs)

    def reset(self) -> StepResult:
        self.actions = []
        observations, infos = self.env.reset(seed=episode_seed(self.seed, self.worker, self.episode))
        return StepResult(observations, {}, {}, {}, infos, episode=self.episode)

    def step(self, actions: dict[str, int]) -> StepResult:
        self.finished = None
        self.actions.append(dict(actions))
        result = StepResult(*self.env.step(actions), episode=self.episode)
        if result.done:
            self.finished = self.snapshot()
            self.episode += 1
            result.next_episode = self.reset()
        return result

    def snapshot(self) -> dict:
        if self.finished is not None:
            return {"episode": self.finished["episode"], "actions": [dict(a) for a in self.finished["actions"]]}
        return {"episode": self.episode, "actions": [dict(a) for a in self.actions]}

    def restore(self, snapshot: dict) -> StepResult:
        """Replay the snapshot's episode from its seed; returns the result the learner last saw."""
        self.episode = int(snapshot["episode"])
        self.finished = None
        result = self.reset()
        for actions in snapshot["actions"]:
            result = self.step({a: int(v) for a, v in actions.items()})
        return result

    def close(self) -> None:
        self.env.close()
