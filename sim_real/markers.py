"""Which fiducial marker sits where: the marker dictionary, and each marker's id, size, height and body offset.

Robots carry one marker on their top face, objects one on their top face, and the room has one at each corner on
the floor (what places a camera in the room, ``sim_real.calibration.extrinsics_from_corners``). A marker's pose in
the room is its body's pose: the body origin lies ``offset`` metres behind the marker's centre along its heading,
and the marker's x axis (its printed left-to-right) points along the body's heading.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from sim_env.layouts.base import OBJECT_SIZE
from sim_env.robots.spec import BACKPACK_OFFSET, HEIGHT, TOP_LENGTH
from sim_real.errors import RealSetupError

DICTIONARIES = tuple(name for name in dir(cv2.aruco) if name.startswith("DICT_"))
# The robot's top face spans BACKPACK_OFFSET .. BACKPACK_OFFSET + TOP_LENGTH along its heading: the marker's centre.
ROBOT_MARKER_OFFSET = BACKPACK_OFFSET + TOP_LENGTH / 2
CORNER_MARGIN = 0.06  # corner markers lie this far outside the room's walls, on the floor


class Role(str, Enum):
    ROBOT = "robot"
    OBJECT = "object"
    CORNER = "corner"


@dataclass(frozen=True)
class MarkerSpec:
    """One physical marker: what it is on, its black square's side, the height of its plane and its body offset."""

    marker_id: int
    role: Role
    name: str  # the agent name, ``object_<k>`` or ``corner_<k>``
    side: float
    height: float
    offset: float = 0.0

    def corners_local(self) -> np.ndarray:
        """The black square's corners (4, 2) in the body frame, in ArUco's order (top-left, top-right,
        bottom-right, bottom-left as printed, the marker's x axis pointing along the body's heading)."""
        h = self.side / 2
        return np.array([[-h, h], [h, h], [h, -h], [-h, -h]]) + np.array([self.offset, 0.0])

    def corners_room(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The black square's corners (4, 3) in the room for a body at (x, y, yaw)."""
        c, s = math.cos(yaw), math.sin(yaw)
        local = self.corners_local()
        xy = local @ np.array([[c, s], [-s, c]]) + (x, y)
        return np.column_stack([xy, np.full(4, self.height)])


@dataclass(frozen=True)
class MarkerLayout:
    """Every marker of a setup, by id; built from the config's ``markers`` section (``from_config``)."""

    dictionary: str
    markers: Mapping[int, MarkerSpec]
    corner_positions: Mapping[int, tuple[float, float]]

    def __post_init__(self):
        if self.dictionary not in DICTIONARIES:
            raise RealSetupError(f"unknown marker dictionary {self.dictionary!r}; valid: {', '.join(DICTIONARIES)}")
        size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList.shape[0]
        bad = sorted(i for i in self.markers if not 0 <= i < size)
        if bad:
            raise RealSetupError(f"marker ids {bad} are not in {self.dictionary} (valid: 0..{size - 1})")

    @property
    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def of_role(self, role: Role) -> list[MarkerSpec]:
        return [m for m in self.markers.values() if m.role is role]

    def robot_marker(self, agent: str) -> MarkerSpec:
        for m in self.of_role(Role.ROBOT):
            if m.name == agent:
                return m
        raise RealSetupError(f"no marker for robot {agent!r}; robots with markers: "
                             f"{', '.join(m.name for m in self.of_role(Role.ROBOT))}")  # fmt: skip

    @classmethod
    def build(cls, robots: Mapping[str, int], objects: Sequence[int], corners: Sequence[int], room: tuple[float, float],
              dictionary: str = "DICT_4X4_50", robot_side: float = 0.045, object_side: float = 0.032,
              corner_side: float = 0.06) -> MarkerLayout:  # fmt: skip
        """A layout from marker ids: robots (agent name -> id), objects (in env object order), the four room corners
        (counter-clockwise from the bottom-left: (-x, -y), (+x, -y), (+x, +y), (-x, +y)) of a room (length, width)."""
        if len(corners) != 4:
            raise RealSetupError(f"give four corner marker ids (bottom-left, bottom-right, top-right, top-left), "
                                 f"got {list(corners)}")  # fmt: skip
        for label, side in (("robot_side", robot_side), ("object_side", object_side), ("corner_side", corner_side)):
            if not side > 0:
                raise RealSetupError(f"{label} must be a positive length in metres, got {side!r}")
        if robot_side > TOP_LENGTH or object_side > OBJECT_SIZE:
            raise RealSetupError(f"markers must fit their top faces: robot_side <= {TOP_LENGTH} m, object_side <= "
                                 f"{OBJECT_SIZE} m (got {robot_side}, {object_side})")  # fmt: skip
        specs: dict[int, MarkerSpec] = {}

        def add(spec: MarkerSpec) -> None:
            if spec.marker_id in specs:
                raise RealSetupError(f"marker id {spec.marker_id} is used twice ({specs[spec.marker_id].name} and "
                                     f"{spec.name})")  # fmt: skip
            specs[spec.marker_id] = spec

        for agent, i in robots.items():
            add(MarkerSpec(int(i), Role.ROBOT, agent, robot_side, HEIGHT, ROBOT_MARKER_OFFSET))
        for k, i in enumerate(objects):
            add(MarkerSpec(int(i), Role.OBJECT, f"object_{k}", object_side, OBJECT_SIZE))
        hl, hw = room[0] / 2 + CORNER_MARGIN, room[1] / 2 + CORNER_MARGIN
        positions = {}
        for k, (i, xy) in enumerate(zip(corners, ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)), strict=True)):
            add(MarkerSpec(int(i), Role.CORNER, f"corner_{k}", corner_side, 0.0))
            positions[int(i)] = xy
        return cls(dictionary, specs, positions)

    def marker_image(self, marker_id: int, pixels: int) -> np.ndarray:
        """The printed black square of ``marker_id``, ``pixels`` square (uint8, 0 black, 255 white)."""
        if marker_id not in self.markers:
            raise RealSetupError(f"marker id {marker_id} is not in this layout; ids: {sorted(self.markers)}")
        return cv2.aruco.generateImageMarker(self.aruco_dictionary, marker_id, pixels)
