"""The radio between a broadcast and its receivers: its frozen configuration and the registry of drop models.

The paper's channel is perfect: every broadcast arrives at once, intact, everywhere. ``CommunicationConfig`` names
what a real radio does instead (docs/communication.md): it loses messages (a drop model, by default independent
drops with probability ``drop``), delivers them ``latency`` ticks late, reaches only ``range`` metres (optionally
not through walls), resends the intention every ``rebroadcast_period`` ticks of an action, and carries at most
``max_waypoints`` waypoints (longer paths are simplified, never cut). ``CommunicationConfig()`` is a perfect radio.

A drop model decides, for each message on each (sender, receiver) link, whether the radio delivers it; range and
line of sight apply on top. Models are registered by name in ``DROP_MODELS`` (a factory ``config -> DropModel``), so
a config stays plain data that YAML and worker processes carry: ``bernoulli`` (independent drops with probability
``drop``) and ``trace`` (the delivered / dropped flags of a recorded packet trace, ``trace=<file>``) are built in.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from sim_env.errors import ConfigTypeError, InvalidConfigError, UnknownNameError
from sim_env.registry import Registry

MIN_MESSAGE_WAYPOINTS = 2  # a start and a selected point


@dataclass(frozen=True)
class CommunicationConfig:
    """How intentions travel from a sender to each receiver (the defaults are a perfect radio).

    Attributes:
        drop: probability that a message is lost on one link (the ``bernoulli`` drop model).
        drop_model: the name of a registered drop model (``DROP_MODELS``): ``bernoulli`` or ``trace``.
        trace: with ``drop_model="trace"``, a text file of per-message flags, 1 delivered and 0 dropped (whitespace
            separated, ``#`` starts a comment); each link reads it in order from a seeded offset, wrapping around.
        latency: physics ticks (1/240 s) between sending a message and its arrival.
        range: metres beyond which a message never arrives (distance between sender and receiver when it is sent);
            None for no limit.
        line_of_sight: a message does not pass through the layout's walls and dividers (checked when it is sent).
        rebroadcast_period: while executing an action, the sender resends its intention every this many ticks of
            the action (a lost message then gets another chance); None sends only at decisions, as the paper does.
        max_waypoints: the most waypoints one message carries; a longer path is simplified to this many (its start
            and selected point kept, the least significant corners removed first), never cut. None for no limit.
        age_channel: add an ``intention_age`` observation channel: every received path drawn with its message's age.
        age_scale_ticks: the age (ticks) that the age channel shows as 1 (older messages are clipped to 1).
    """

    drop: float = 0.0
    drop_model: str = "bernoulli"
    trace: str | None = None
    latency: int = 0
    range: float | None = None
    line_of_sight: bool = False
    rebroadcast_period: int | None = None
    max_waypoints: int | None = None
    age_channel: bool = False
    age_scale_ticks: int = 960

    def __post_init__(self) -> None:
        if isinstance(self.drop, bool) or not isinstance(self.drop, int | float) or not 0.0 <= self.drop <= 1.0:
            raise InvalidConfigError(f"communication drop must be a probability in [0, 1], got {self.drop!r}")
        object.__setattr__(self, "drop", float(self.drop))
        DROP_MODELS[self.drop_model]  # an unknown name lists the registered ones
        if self.trace is not None and not isinstance(self.trace, str | Path):
            raise ConfigTypeError(f"communication trace must be a file path, got {self.trace!r}")
        if self.trace is not None:
            object.__setattr__(self, "trace", str(self.trace))
        if (self.drop_model == "trace") != (self.trace is not None):
            raise InvalidConfigError(
                "communication drop_model='trace' needs trace=<file of 0/1 flags>, and trace "
                f"is read only by it (got drop_model={self.drop_model!r}, trace={self.trace!r})"
            )
        if self.trace is not None:
            read_trace(self.trace)  # a missing or malformed file is refused here, before any env is built
        if self.drop_model != "bernoulli" and self.drop:
            raise InvalidConfigError(f"communication drop={self.drop} is the bernoulli model's probability; the "
                                     f"{self.drop_model!r} model decides the drops itself")  # fmt: skip
        _check_int("latency", self.latency, 0)
        if self.range is not None:
            if isinstance(self.range, bool) or not isinstance(self.range, int | float) or not self.range >= 0:
                raise InvalidConfigError(f"communication range must be metres >= 0 or None, got {self.range!r}")
            object.__setattr__(self, "range", None if math.isinf(self.range) else float(self.range))
        for flag in ("line_of_sight", "age_channel"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigTypeError(f"communication {flag} must be a bool, not {getattr(self, flag)!r}")
        if self.rebroadcast_period is not None:
            _check_int("rebroadcast_period", self.rebroadcast_period, 1)
        if self.max_waypoints is not None:
            _check_int("max_waypoints", self.max_waypoints, MIN_MESSAGE_WAYPOINTS)
        _check_int("age_scale_ticks", self.age_scale_ticks, 1)

    def to_dict(self) -> dict:
        """The fields as plain values (what ``make_communication`` takes back, and YAML can hold)."""
        return dataclasses.asdict(self)


def _check_int(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InvalidConfigError(f"communication {name} must be an integer >= {minimum}, got {value!r}")


def make_communication(value: CommunicationConfig | Mapping | None) -> CommunicationConfig | None:
    """A ``CommunicationConfig`` from itself, a mapping of its fields (unknown keys refused) or None (the paper)."""
    if value is None or isinstance(value, CommunicationConfig):
        return value
    if not isinstance(value, Mapping):
        raise ConfigTypeError(f"communication must be a CommunicationConfig, a mapping of its fields or None, not "
                              f"{value!r}")  # fmt: skip
    valid = [f.name for f in dataclasses.fields(CommunicationConfig)]
    for key in value:
        if key not in valid:
            raise UnknownNameError("communication key", key, valid)
    return CommunicationConfig(**value)


class DropModel(Protocol):
    """Decides whether the radio delivers each message on each link (range and line of sight apply on top)."""

    def reset(self, rng: np.random.Generator, num_agents: int) -> None:
        """Start an episode; ``rng`` is the env's seeded communication stream (the only randomness to use)."""

    def delivered(self, sender: int, receiver: int, tick: int) -> bool:
        """Whether the message ``sender`` sends at ``tick`` reaches ``receiver`` (asked once per message and link,
        senders' messages in the order they are sent, receivers in agent order)."""


class BernoulliDrops:
    """Each message is lost on each link independently with probability ``drop`` (one draw per message and link)."""

    def __init__(self, config: CommunicationConfig):
        self.drop = config.drop

    def reset(self, rng: np.random.Generator, num_agents: int) -> None:
        self.rng = rng

    def delivered(self, sender: int, receiver: int, tick: int) -> bool:
        return bool(self.rng.random() >= self.drop)  # one draw always, so p = 0 and p = 1 keep the stream aligned


def read_trace(path: str | Path) -> np.ndarray:
    """The flags of a packet trace file (1 delivered, 0 dropped; whitespace separated; ``#`` comments) as bools."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidConfigError(f"cannot read the communication trace {path}: {exc}") from exc
    flags = []
    for number, line in enumerate(text.splitlines(), 1):
        for token in line.split("#")[0].split():
            if token not in ("0", "1"):
                raise InvalidConfigError(f"communication trace {path}, line {number}: {token!r} is not a flag; "
                                         "write 1 for a delivered message and 0 for a dropped one")  # fmt: skip
            flags.append(token == "1")
    if not flags:
        raise InvalidConfigError(f"communication trace {path} holds no flags (1 delivered, 0 dropped)")
    return np.array(flags, bool)


class TraceDrops:
    """A recorded packet trace replayed on every link: each link reads the flags in order from its own seeded offset
    (so links are not in lockstep), wrapping around at the end."""

    def __init__(self, config: CommunicationConfig):
        self.flags = read_trace(config.trace)

    def reset(self, rng: np.random.Generator, num_agents: int) -> None:
        self.cursor = rng.integers(len(self.flags), size=(num_agents, num_agents))

    def delivered(self, sender: int, receiver: int, tick: int) -> bool:
        k = self.cursor[sender, receiver]
        self.cursor[sender, receiver] = (k + 1) % len(self.flags)
        return bool(self.flags[k])


DROP_MODELS: Registry[Callable[[CommunicationConfig], DropModel]] = Registry("drop model")
DROP_MODELS.register("bernoulli", BernoulliDrops)
DROP_MODELS.register("trace", TraceDrops)
