"""Frozen, validated configuration of one environment; unknown keys and impossible teams are errors."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from sim_env.errors import ConfigTypeError, InvalidConfigError, UnknownNameError
from sim_env.intention.communication import CommunicationConfig, make_communication
from sim_env.intention.encodings import PATH_ENCODINGS
from sim_env.layouts import LAYOUTS
from sim_env.perception.cameras import CAMERAS
from sim_env.robots.types import ROBOT_TYPES
from sim_env.tasks.rewards import RewardWeights
from sim_env.tasks.task import TASKS as TASK_REGISTRY

# The names users pass, derived from the registries that hold the things themselves.
TASKS = TASK_REGISTRY.names()
INTENTIONS = ("none", *PATH_ENCODINGS.names())
INTENTION_CHANNELS = ("spatial", "nonspatial")
CAMERA_NAMES = CAMERAS.names()
MAX_GROUPS = 4
MAX_ROBOTS_PER_GROUP = 8
# Below these the robots (about 0.2 m wide) and their surroundings no longer fit in a meaningful raster.
MIN_PIXELS_PER_METRE = 16
MIN_ACTION_MAP_SIZE = 8

TeamSpec = str | Mapping[str, int] | Sequence[tuple[str, int]]


def parse_team(team: TeamSpec) -> tuple[tuple[str, int], ...]:
    """Normalise ``"lifting_2_pushing_2"``, ``{"lifting": 2, "pushing": 2}`` or pairs into ((type, count), ...)."""
    if isinstance(team, str):
        parts = team.split("_")
        if len(parts) % 2:
            raise InvalidConfigError(f"team {team!r} must alternate robot types and counts, e.g. 'lifting_2_pushing_2'")
        pairs = []
        for name, count in zip(parts[::2], parts[1::2], strict=True):
            if not count.isdigit():
                raise InvalidConfigError(f"team {team!r}: count {count!r} for {name!r} is not a positive integer")
            pairs.append((name, int(count)))
    elif isinstance(team, Mapping):
        pairs = list(team.items())
    elif isinstance(team, Sequence):
        pairs = [tuple(t) for t in team]
    else:
        raise ConfigTypeError(
            f"team must be a string, a mapping or a sequence of (type, count) pairs, not {type(team)!r}"
        )
    if not pairs:
        raise InvalidConfigError("team must contain at least one robot group")
    if len(pairs) > MAX_GROUPS:
        raise InvalidConfigError(f"team {team!r} has {len(pairs)} groups; at most {MAX_GROUPS} are supported")
    seen = set()
    for name, count in pairs:
        ROBOT_TYPES[name]  # raises UnknownNameError listing the types
        if name in seen:
            raise InvalidConfigError(f"team {team!r} lists robot type {name!r} twice; give each type one count")
        seen.add(name)
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_ROBOTS_PER_GROUP:
            raise InvalidConfigError(
                f"team {team!r}: count {count!r} for {name!r} must be an integer in 1..{MAX_ROBOTS_PER_GROUP}"
            )
    return tuple((str(n), int(c)) for n, c in pairs)


def team_name(team: tuple[tuple[str, int], ...]) -> str:
    return "_".join(f"{n}_{c}" for n, c in team)


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment instance.

    Attributes:
        team: robot groups in order, e.g. (("lifting", 2), ("throwing", 2)); the order fixes agent order and the
            group values painted into the overhead map.
        layout: one of the six room layouts.
        task: ``foraging`` (objects into the top-right receptacle) or ``rescue`` (no receptacle).
        intention: how the other agents' broadcast paths enter the observation as a map: ``ramp`` (the paper's
            method), ``binary``, ``line``, ``circle`` or ``none``.
        intention_channels: the paper's baselines: ``spatial`` (one dot map per other agent, closest first) or
            ``nonspatial`` (two constant channels per other agent with its target's offset); None for neither.
        history: add a map of the path the other agents have already travelled in their current actions.
        predicted_intention: leave the intention map out of the observation and return the ground-truth ramp map
            as ``infos[agent]["intention_target"]``, the supervision target of a predicting network.
        communication: the radio between a broadcast and its receivers (``CommunicationConfig`` or a mapping of its
            fields: drops, latency, range, ...; docs/communication.md). None, the default, is the paper's perfect
            channel; a config, even the perfect ``CommunicationConfig()``, adds what each agent received to its infos.
        partial_observations: build each agent's map from its own forward-facing RGB-D camera (the paper's setting);
            False gives every agent the ground-truth map.
        camera: how a capture is produced when ``partial_observations`` is on: ``raycast`` (the default, a 2.5-D
            viewshed of the scene, held to >= 97 % agreement with rendering by the tests) or ``render`` (PyBullet's
            TinyRenderer at the reference's 277 x 156, the reference path).
        inactivity_cutoff_per_robot: decisions per robot without any object removed before the episode truncates.
        max_cycles: optional hard limit on env steps (decision events), as a truncation.
        rewards: weights of the named reward terms.
        pixels_per_metre: resolution of the overhead maps (the paper's 96 px per metre).
        action_map_size: side of the egocentric observation and spatial action map in pixels (the paper's 96).
    """

    team: tuple[tuple[str, int], ...] = (("lifting", 4),)
    layout: str = "small_empty"
    task: str = "foraging"
    intention: str = "none"
    intention_channels: str | None = None
    history: bool = False
    predicted_intention: bool = False
    communication: CommunicationConfig | None = None
    partial_observations: bool = True
    camera: str = "raycast"
    inactivity_cutoff_per_robot: int = 100
    max_cycles: int | None = None
    rewards: RewardWeights = field(default_factory=RewardWeights)
    pixels_per_metre: int = 96
    action_map_size: int = 96

    def __post_init__(self) -> None:
        object.__setattr__(self, "team", parse_team(self.team))
        LAYOUTS[self.layout]
        task = TASK_REGISTRY[self.task]
        if self.intention not in INTENTIONS:
            raise UnknownNameError("intention", self.intention, INTENTIONS)
        if self.intention_channels is not None and self.intention_channels not in INTENTION_CHANNELS:
            raise UnknownNameError("intention_channels value", self.intention_channels, INTENTION_CHANNELS)
        for flag in ("partial_observations", "history", "predicted_intention"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigTypeError(f"{flag} must be a bool, not {getattr(self, flag)!r}")
        if self.predicted_intention and self.intention not in ("none", "ramp"):
            raise InvalidConfigError(
                f"predicted_intention predicts the ramp map; it cannot be combined with intention={self.intention!r}"
            )
        object.__setattr__(self, "communication", make_communication(self.communication))
        if (
            self.communication is not None
            and self.communication.age_channel
            and (self.intention == "none" or self.predicted_intention)
        ):
            raise InvalidConfigError(
                "communication age_channel draws the received paths beside the intention map; it "
                "needs a path encoding (intention='ramp', ...) without predicted_intention"
            )
        CAMERAS[self.camera]
        outside = sorted({n for n, _ in self.team} - set(task.robot_types))
        if outside:
            others = [n for n in TASK_REGISTRY if set(outside) <= set(TASK_REGISTRY[n].robot_types)]
            raise InvalidConfigError(
                f"the {task.name} task takes {', '.join(task.robot_types)} robots only; {', '.join(outside)} robots "
                f"do the {' or '.join(others) or 'no single'} task (team {team_name(self.team)})"
            )
        _check_int("inactivity_cutoff_per_robot", self.inactivity_cutoff_per_robot, 1)
        if self.max_cycles is not None:
            _check_int("max_cycles", self.max_cycles, 1)
        if not isinstance(self.rewards, RewardWeights):
            object.__setattr__(self, "rewards", make_reward_weights(self.rewards))
        _check_int("pixels_per_metre", self.pixels_per_metre, MIN_PIXELS_PER_METRE)
        _check_int("action_map_size", self.action_map_size, MIN_ACTION_MAP_SIZE)
        if self.action_map_size % 2:
            # The agent sits on the corner between the map's four central pixels.
            raise InvalidConfigError(f"action_map_size must be even, got {self.action_map_size!r}")

    @property
    def num_robots(self) -> int:
        return sum(c for _, c in self.team)

    @property
    def team_name(self) -> str:
        return team_name(self.team)


def _check_int(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InvalidConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


def make_reward_weights(values: Mapping[str, float]) -> RewardWeights:
    if not isinstance(values, Mapping):
        raise ConfigTypeError(f"rewards must be a RewardWeights or a mapping of term -> weight, not {type(values)!r}")
    valid = [f.name for f in dataclasses.fields(RewardWeights)]
    for key in values:
        if key not in valid:
            raise UnknownNameError("reward term", key, valid)
    return RewardWeights(**values)  # RewardWeights refuses anything but finite numbers, naming the term


def make_config(**kwargs) -> EnvConfig:
    """Build an ``EnvConfig``, rejecting unknown keys with the list of valid ones."""
    valid = [f.name for f in dataclasses.fields(EnvConfig)]
    for key in kwargs:
        if key not in valid:
            raise UnknownNameError("keyword argument", key, valid)
    return EnvConfig(**kwargs)


EXPERIMENT_PATTERN = re.compile(r"^(?P<team>[a-z_0-9]+)-(?P<layout>[a-z_]+)-(?P<variant>[a-z_]+)$")
