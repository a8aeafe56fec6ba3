"""The tasks by name (``EnvConfig.task``): what each asks of the scene, the team and the observation.

Every part of the env that differs between foraging and rescue asks the task, never its name: whether the room
has a receptacle (objects count when they reach it; the layout places it; the observation shows the distance to
it), and which robot types may take part.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_env.errors import InvalidConfigError
from sim_env.registry import Registry


@dataclass(frozen=True)
class Task:
    """One task of the paper.

    Attributes:
        name: the registered name.
        has_receptacle: objects are gathered by bringing them into the receptacle (foraging); without one, a robot
            removes an object by reaching it (rescue).
        robot_types: the robot types that can take part.
        description: one line for listings.
    """

    name: str
    has_receptacle: bool
    robot_types: tuple[str, ...]
    description: str

    def scene_channel_names(self) -> tuple[str, ...]:
        """The observation's scene channels in order (the distance to the receptacle only where there is one)."""
        return ("overhead", "agents", *(("receptacle_distance",) if self.has_receptacle else ()), "agent_distance")


TASKS: Registry[Task] = Registry("task")
TASKS.register("foraging", Task("foraging", True, ("lifting", "pushing", "throwing"),
                                "move every object into the receptacle in the top-right corner"))  # fmt: skip
TASKS.register("rescue", Task("rescue", False, ("rescue",), "reach every object (a person to rescue)"))


def task_for_team(robot_types) -> str:
    """The task a team of these robot types does (the first registered task that admits all of them)."""
    names = set(robot_types)
    for name in TASKS:
        if names <= set(TASKS[name].robot_types):
            return name
    raise InvalidConfigError(f"no task admits a team of {sorted(names)}")
