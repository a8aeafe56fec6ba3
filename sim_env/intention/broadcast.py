"""Intention broadcasts: the waypoint lists agents send, and how a receiver splits them at the sender's position.

A broadcast is what the paper's agents communicate: the intended path as (x, y) waypoints in world metres, from
where the sender was when it chose the action to the selected point. Receivers know the sender's current position
(agents' poses are observed, as in the paper) and render the part of the path not yet travelled (or, for history
maps, the part already travelled); they never look at the sender's controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_env.intention.kernels import nearest_segment


@dataclass(frozen=True)
class Broadcast:
    """One agent's latest intention: its index and its path (K >= 2, 2), float32 world metres."""

    sender: int
    path: np.ndarray


def _nearest_segment(path: np.ndarray, position: np.ndarray) -> int:
    """Index k of the path segment (path[k], path[k + 1]) closest to ``position``; later segments win ties."""
    return nearest_segment(path, float(position[0]), float(position[1]))


def remaining_path(path: np.ndarray, position) -> np.ndarray:
    """The part of ``path`` still ahead of a sender at ``position``: [position, path[k + 1], ..., path[-1]]."""
    path = np.asarray(path, dtype=np.float64)
    position = np.asarray(position, dtype=np.float64)
    k = _nearest_segment(path, position)
    return np.vstack([position[None], path[k + 1 :]])


def travelled_path(path: np.ndarray, position) -> np.ndarray:
    """The part already travelled, walked backwards: [position, path[k], path[k - 1], ..., path[0]]."""
    path = np.asarray(path, dtype=np.float64)
    position = np.asarray(position, dtype=np.float64)
    k = _nearest_segment(path, position)
    return np.vstack([position[None], path[k::-1]])
