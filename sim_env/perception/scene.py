"""What perception may read of the simulation: a read-only view of the scene, as protocols.

Cameras, agent maps and the observation builder take a ``SceneView`` instead of the simulation itself, so
perception depends on no simulation module (the simulation satisfies the protocol; so could a recorded or a
real-world scene).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:  # annotations only: these modules sit below perception and never import it
    from sim_env.geometry.grid import MapGrid
    from sim_env.layouts.base import LayoutGeometry
    from sim_env.robots.spec import RobotSpec
    from sim_env.world.physics import World


class SeenRobot(Protocol):
    """A robot as a camera or a map sees it."""

    index: int
    group: int
    spec: RobotSpec
    carried_object: int | None

    @property
    def carrying(self) -> bool: ...

    def pose(self) -> tuple[float, float, float]: ...


class SceneObjects(Protocol):
    """The objects' bodies and which of them are still in the scene."""

    ids: list[int]

    def available(self) -> np.ndarray: ...

    def poses(self, indices) -> np.ndarray: ...


class SceneView(Protocol):
    """The scene at this moment: its grid, layout, world, objects and robots (read, never written)."""

    grid: MapGrid
    layout: LayoutGeometry
    world: World
    objects: SceneObjects
    robots: Sequence[SeenRobot]
