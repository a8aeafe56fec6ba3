"""The objects (4.4 cm cubes): their bodies and whether each is available, held by a robot, or removed."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import pybullet as p

from sim_env.world.physics import REMOVED_POSITION, World, yaw_of


class ObjectStatus(IntEnum):
    AVAILABLE = 0
    HELD = 1  # lifted, thrown (in flight) or otherwise in a robot's hands
    REMOVED = 2


# Plain ints: comparing an int8 array with an IntEnum member takes about three times as long.
_AVAILABLE = int(ObjectStatus.AVAILABLE)
_REMOVED = int(ObjectStatus.REMOVED)


class ObjectSet:
    """Object bodies in creation order and their status."""

    def __init__(self, world: World, ids: list[int]):
        self.world = world
        self.ids = list(ids)
        self.status = np.zeros(len(ids), dtype=np.int8)
        self.body_index = {b: k for k, b in enumerate(self.ids)}
        # Poses read since the world last changed (World.version): a decision reads them several times unchanged.
        self._pose_rows: list[tuple[float, float, float, float] | None] = [None] * len(self.ids)
        self._pose_version = world.version

    def __len__(self) -> int:
        return len(self.ids)

    def available(self) -> np.ndarray:
        return np.flatnonzero(self.status == _AVAILABLE)

    @property
    def num_removed(self) -> int:
        return int(np.count_nonzero(self.status == _REMOVED))

    def poses(self, indices: np.ndarray | None = None) -> np.ndarray:
        """(n, 4) array of x, y, z, yaw (of every object, or of ``indices`` in that order)."""
        world = self.world
        if self._pose_version != world.version:
            self._pose_rows = [None] * len(self.ids)
            self._pose_version = world.version
        cached = self._pose_rows
        cid = world.client
        ids = self.ids
        rows = []
        for k in range(len(ids)) if indices is None else np.asarray(indices).tolist():
            row = cached[k]
            if row is None:
                (x, y, z), quaternion = p.getBasePositionAndOrientation(ids[k], physicsClientId=cid)
                row = cached[k] = (x, y, z, yaw_of(quaternion))
            rows.append(row)
        return np.array(rows, dtype=np.float64).reshape(-1, 4)

    def remove(self, k: int) -> None:
        self.status[k] = ObjectStatus.REMOVED
        self.world.teleport(self.ids[k], REMOVED_POSITION)

    def hold(self, k: int) -> None:
        self.status[k] = ObjectStatus.HELD

    def release(self, k: int) -> None:
        self.status[k] = ObjectStatus.AVAILABLE
