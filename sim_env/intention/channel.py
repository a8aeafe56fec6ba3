"""The radio at work: messages sent, lost or delayed on each link, and each receiver's newest message per sender.

A sender sends a message when it chooses an action (its intended path), every ``rebroadcast_period`` ticks of the
action if asked, and one without a path when its action ends (it has no intention now: receivers stop drawing it).
Each message is offered to every other agent: the drop model decides whether the radio delivers it on that link,
then range and line of sight (both checked where sender and receiver are when it is sent), and a delivered message
arrives ``latency`` ticks after it was sent. A receiver keeps the newest message that has arrived from each sender;
a lost message leaves the previous one in place.

With the perfect radio (``CommunicationConfig()``) every message arrives at once, so a receiver holds exactly the
senders' current broadcasts, and observations are the same bit for bit as without a channel (a test holds this).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_env.geometry.grid import MapGrid
from sim_env.intention.broadcast import Broadcast
from sim_env.intention.communication import DROP_MODELS, CommunicationConfig


@dataclass(frozen=True)
class Message:
    """What one sender put on the air at ``sent_tick``: its broadcast, or None once it has no intention."""

    sender: int
    sent_tick: int
    broadcast: Broadcast | None


@dataclass(frozen=True)
class Received:
    """A receiver's newest message from one sender and its age (ticks since it was sent)."""

    message: Message
    age: int

    @property
    def broadcast(self) -> Broadcast | None:
        return self.message.broadcast


def simplify_path(path: np.ndarray, max_waypoints: int) -> np.ndarray:
    """``path`` with at most ``max_waypoints`` vertices: its start and end kept, and interior vertices removed one at
    a time, each time the one closest to the segment between its neighbours (the corner that changes the path least;
    the first on ties). A path that fits is returned as it is."""
    path = np.asarray(path)
    if len(path) <= max_waypoints:
        return path
    keep = list(range(len(path)))
    points = path.astype(np.float64)
    while len(keep) > max_waypoints:
        p = points[keep]
        a, b, c = p[:-2], p[1:-1], p[2:]
        ac = c - a
        length2 = np.einsum("ij,ij->i", ac, ac)
        t = np.clip(np.einsum("ij,ij->i", b - a, ac) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        deviation = np.linalg.norm(a + t[:, None] * ac - b, axis=1)
        del keep[int(np.argmin(deviation)) + 1]
    out = path[keep].copy()
    out.setflags(write=False)  # receivers share it, as they share a broadcast
    return out


def line_of_sight(grid: MapGrid, occupancy: np.ndarray, a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether the straight line from ``a`` to ``b`` (world metres) crosses no obstacle cell of ``occupancy``.

    The line is sampled at least twice per cell, so it cannot step over a wall one cell thick.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    samples = math.ceil(2 * float(np.hypot(*(b - a))) * grid.pixels_per_metre) + 2
    points = a + np.linspace(0.0, 1.0, samples)[:, None] * (b - a)
    i, j = grid.world_to_pixel(points)
    return not bool(occupancy[i, j].any())


class Channel:
    """The links between ``num_agents`` agents under one ``CommunicationConfig``; ``reset`` starts an episode."""

    def __init__(self, config: CommunicationConfig, num_agents: int):
        self.config = config
        self.num_agents = num_agents
        self.drops = DROP_MODELS[config.drop_model](config)

    def reset(self, rng: np.random.Generator, grid: MapGrid, occupancy: np.ndarray) -> None:
        """Empty every link; ``rng`` is the episode's communication stream, ``occupancy`` the walls (line of sight)."""
        n = self.num_agents
        self.drops.reset(rng, n)
        self.grid, self.occupancy = grid, occupancy
        self._in_flight = [[deque() for _ in range(n)] for _ in range(n)]  # [receiver][sender]: (arrival, message)
        self._newest: list[list[Message | None]] = [[None] * n for _ in range(n)]  # [receiver][sender]
        self.delivered = np.zeros(n, np.int64)  # messages that arrived at each receiver (counted as it reads them)
        self.lost = np.zeros(n, np.int64)  # messages to each receiver that never arrive

    def send(self, sender: int, tick: int, broadcast: Broadcast | None, positions: np.ndarray) -> None:
        """Offer ``sender``'s message of ``tick`` to every other agent; ``positions`` (num_agents, 2) are the agents'
        positions now (metres). ``broadcast`` None says the sender has no intention any more."""
        limit = self.config.max_waypoints
        if broadcast is not None and limit is not None and len(broadcast.path) > limit:
            broadcast = Broadcast(broadcast.sender, simplify_path(broadcast.path, limit))
        message = Message(sender, tick, broadcast)
        arrival = tick + self.config.latency
        for receiver in range(self.num_agents):
            if receiver == sender:
                continue
            # The drop model is asked first and for every link, so range and walls never shift its random stream.
            if self.drops.delivered(sender, receiver, tick) and self._reaches(positions[sender], positions[receiver]):
                self._in_flight[receiver][sender].append((arrival, message))
            else:
                self.lost[receiver] += 1

    def _reaches(self, a: np.ndarray, b: np.ndarray) -> bool:
        config = self.config
        if config.range is not None and math.hypot(a[0] - b[0], a[1] - b[1]) > config.range:
            return False
        return not config.line_of_sight or line_of_sight(self.grid, self.occupancy, a, b)

    def inbox(self, receiver: int, tick: int) -> list[Received | None]:
        """Per sender (agent order): the newest message that has reached ``receiver`` by ``tick``, or None."""
        out: list[Received | None] = []
        newest = self._newest[receiver]
        for sender, queue in enumerate(self._in_flight[receiver]):
            # One latency for every message, so a link's messages arrive in the order they were sent.
            while queue and queue[0][0] <= tick:
                newest[sender] = queue.popleft()[1]
                self.delivered[receiver] += 1
            message = newest[sender]
            out.append(None if message is None else Received(message, tick - message.sent_tick))
        return out
