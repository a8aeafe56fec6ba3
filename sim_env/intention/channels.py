"""Which intention inputs an observation carries, their names in order, and how they are built from broadcasts."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_env.geometry.grid import MapGrid
from sim_env.intention.broadcast import Broadcast, remaining_path, travelled_path
from sim_env.intention.encodings import PATH_ENCODINGS, age_map, nonspatial_values, ramp_map, spatial_channels


@dataclass(frozen=True)
class Sender:
    """Another agent as a receiver sees it: its observed position, the newest broadcast received from it (None when
    it has no intention or none has arrived) and that message's age in ticks."""

    position: tuple[float, float]
    broadcast: Broadcast | None
    age: int = 0

    @property
    def path(self) -> np.ndarray | None:
        return None if self.broadcast is None else self.broadcast.path


@dataclass(frozen=True)
class IntentionInputs:
    """The intention part of the observation, in this order (docs/behaviour.md#observation-channels).

    Attributes:
        intention: path encoding of the intention map, or ``none``.
        channels: ``spatial`` / ``nonspatial`` per-agent baseline channels, or None.
        history: whether a map of the already-travelled paths comes first.
        predicted: the intention map is left out of the observation (it becomes a supervision target).
        num_others: the number of other agents (one slot each for the baseline channels).
        age_channel: an ``intention_age`` map follows the intention map: the received paths drawn with their
            messages' ages (``age_map``), scaled so that ``age_scale_ticks`` is 1.
    """

    intention: str = "none"
    channels: str | None = None
    history: bool = False
    predicted: bool = False
    num_others: int = 0
    age_channel: bool = False
    age_scale_ticks: int = 1

    @property
    def has_intention_map(self) -> bool:
        return self.intention != "none" and not self.predicted

    def names(self) -> tuple[str, ...]:
        names = []
        if self.history:
            names.append("history")
        if self.has_intention_map:
            names.append("intention")
            if self.age_channel:
                names.append("intention_age")
        if self.channels == "spatial":
            names += [f"intention_slot_{k}" for k in range(self.num_others)]
        elif self.channels == "nonspatial":
            for k in range(self.num_others):
                names += [f"intention_slot_{k}_right", f"intention_slot_{k}_forward"]
        return tuple(names)

    def maps(self, senders: Sequence[Sender], grid: MapGrid) -> list[np.ndarray]:
        """The global-frame maps, in ``names`` order; ``senders`` are the other agents, closest first."""
        active = [s for s in senders if s.path is not None]
        layers = []
        if self.history:
            layers.append(ramp_map([travelled_path(s.path, s.position) for s in active], grid))
        if self.has_intention_map:
            remaining = [remaining_path(s.path, s.position) for s in active]
            layers.append(PATH_ENCODINGS[self.intention](remaining, grid))
            if self.age_channel:
                layers.append(age_map(remaining, [s.age for s in active], grid, self.age_scale_ticks))
        if self.channels == "spatial":
            layers += spatial_channels([None if s.path is None else s.path[-1] for s in senders], grid)
        return layers

    def constants(self, pose: tuple[float, float, float], senders: Sequence[Sender]) -> np.ndarray:
        """The non-spatial channels' values (empty unless ``channels == "nonspatial"``)."""
        if self.channels != "nonspatial":
            return np.zeros(0, np.float32)
        return nonspatial_values(pose, [None if s.path is None else s.path[-1] for s in senders])

    def target(self, senders: Sequence[Sender], grid: MapGrid) -> np.ndarray:
        """The ground-truth ramp map a predicting network learns (used with ``predicted``)."""
        return ramp_map([remaining_path(s.path, s.position) for s in senders if s.path is not None], grid)
