"""The paper's experiment matrix as compositions of team x layout x variant (docs/behaviour.md#experiment-matrix)."""

from __future__ import annotations

from dataclasses import dataclass

from sim_env.config import EXPERIMENT_PATTERN, parse_team
from sim_env.errors import UnknownNameError
from sim_env.tasks.task import task_for_team

ALL_LAYOUTS = ("small_empty", "small_divider", "large_empty", "large_doors", "large_tunnels", "large_rooms")
BASE_TEAMS = {
    "lifting_1": ALL_LAYOUTS,
    "lifting_4": ALL_LAYOUTS,
    "pushing_1": ("small_empty", "small_divider", "large_empty"),
    "pushing_4": ("small_empty", "small_divider", "large_empty"),
    "rescue_1": ("small_empty", "large_empty"),
    "rescue_4": ("small_empty", "large_empty"),
    "lifting_2_pushing_2": ("large_empty", "large_doors", "large_rooms"),
    "lifting_2_throwing_2": ("large_empty", "large_doors"),
}
COMPARISON_VARIANTS = ("binary", "line", "circle", "spatial", "nonspatial", "history", "predicted",
                       "predicted_with_history")  # fmt: skip


@dataclass(frozen=True)
class Variant:
    """How a variant changes the environment's observation (the learner reads ``predicted``)."""

    intention: str = "none"
    intention_channels: str | None = None
    history: bool = False
    predicted: bool = False


VARIANTS = {
    "base": Variant(),
    "ours": Variant(intention="ramp"),
    "binary": Variant(intention="binary"),
    "line": Variant(intention="line"),
    "circle": Variant(intention="circle"),
    "spatial": Variant(intention_channels="spatial"),
    "nonspatial": Variant(intention_channels="nonspatial"),
    "history": Variant(history=True),
    "predicted": Variant(predicted=True),
    "predicted_with_history": Variant(history=True, predicted=True),
}


def experiment_names() -> tuple[str, ...]:
    """All 91 experiment names of the paper's matrix."""
    names = [f"{team}-{layout}-base" for team, layouts in BASE_TEAMS.items() for layout in layouts]
    names += [f"{team}-{layout}-ours" for team, layouts in BASE_TEAMS.items() if not team.endswith("_1")
              for layout in layouts]  # fmt: skip
    names += [f"lifting_4-{layout}-{variant}" for variant in COMPARISON_VARIANTS for layout in ALL_LAYOUTS]
    return tuple(names)


def experiment_settings(name: str) -> dict:
    """Keyword arguments of ``sim_env.parallel_env`` for an experiment name, plus ``variant``."""
    if not isinstance(name, str) or name not in _NAMES:
        m = EXPERIMENT_PATTERN.match(name) if isinstance(name, str) else None
        note = "" if m else "experiment names look like '<team>-<layout>-<variant>'"
        raise UnknownNameError("experiment", name, _NAMES, note, listed_by="sim_env.experiments()")
    team, layout, variant = name.split("-")
    v = VARIANTS[variant]
    return {
        "team": parse_team(team),
        "layout": layout,
        "task": task_for_team(n for n, _ in parse_team(team)),
        "intention": v.intention,
        "intention_channels": v.intention_channels,
        "history": v.history,
        "predicted_intention": v.predicted,
        "variant": variant,
    }


_NAMES = experiment_names()
