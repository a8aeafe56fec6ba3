"""What an inspector drives: a paper experiment's env (random or manual actions), or a trained run's env and policy.

A source is resolved once, when the server starts, so that a bad name or a folder that is not a run is refused on the
command line; each browser session then builds its own env from it (the policy's weights are shared, read-only).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import sim_env
from marl_agents.errors import InspectorError
from sim_env.errors import did_you_mean

if TYPE_CHECKING:
    from marl_agents.policy import TeamPolicy

TRAINED, RANDOM = "trained", "random"


@dataclass(frozen=True)
class Source:
    """An env factory (``render_mode="rgb_array"``) and, for a trained run, its policy and evaluation epsilon."""

    label: str
    make_env: Callable[[], Any]
    policy: TeamPolicy | None = None
    epsilon: float = 0.0
    snapshot: str | None = None
    # Several sessions act with one policy; a forward pass holds this so the network is never entered twice at once.
    policy_lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)

    @property
    def policies(self) -> tuple[str, ...]:
        """The policies a session can act with, the default first."""
        return (TRAINED, RANDOM) if self.policy is not None else (RANDOM,)


def resolve_source(target: str | Path) -> Source:
    """A run folder written by ``marl-train`` (its latest policy snapshot) or a paper experiment name.

    Raises ``InspectorError`` (or the loader's ``ConfigError`` / ``CheckpointError``) naming what was wrong.
    """
    path = Path(target)
    if path.is_dir():
        return _run_source(path)
    name = str(target)
    if name in sim_env.experiments():
        return Source(label=name, make_env=lambda: sim_env.parallel_env(name, render_mode="rgb_array"))
    raise InspectorError(
        f"{name!r} is neither a run folder nor an experiment name{did_you_mean(name, sim_env.experiments())}; "
        "give a folder written by marl-train or one of the 91 names of sim_env.experiments(), e.g. "
        "rescue_1-small_empty-base"
    )


def _run_source(run_dir: Path) -> Source:
    from marl_agents.evaluate import load_policy
    from marl_agents.trainer import make_env

    if not (run_dir / "config.yaml").is_file():
        raise InspectorError(f"{run_dir} is a folder but not a run folder: it has no config.yaml (marl-train writes "
                             "one in every run folder)")  # fmt: skip
    config, policy, snapshot = load_policy(run_dir)
    return Source(label=f"{config.experiment} ({run_dir.name}, {snapshot.name})",
                  make_env=lambda: make_env(config, render_mode="rgb_array"), policy=policy,
                  epsilon=float(config.eval_epsilon), snapshot=str(snapshot))  # fmt: skip
