"""Layout data: what a room contains, as plain geometry the world builder and the maps both read."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

WALL_HEIGHT = 0.1
WALL_THICKNESS = 1.4
OPENING = 0.18
DIVIDER_THICKNESS = 0.05
RECEPTACLE_SIZE = 0.15
# The objects: cubes of this side (every layer that places, draws or grasps them reads it here).
OBJECT_SIZE = 0.044
OBJECT_HALF = OBJECT_SIZE / 2
# Side of the square a rounded corner fills; its inner face is a quarter circle of this radius (three chords).
CORNER_SIDE = 0.1006834873


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle box standing on the floor, WALL_HEIGHT tall."""

    center: tuple[float, float]
    size: tuple[float, float]

    def polygon(self) -> np.ndarray:
        (cx, cy), (sx, sy) = self.center, self.size
        hx, hy = sx / 2, sy / 2
        return np.array([(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)])


@dataclass(frozen=True)
class Corner:
    """A rounded corner filling the concave angle at ``apex``; ``inward`` is (+-1, +-1), the free quadrant."""

    apex: tuple[float, float]
    inward: tuple[int, int]

    def pieces(self) -> list[np.ndarray]:
        """The three convex triangles (world xy) that approximate the filled region between the walls and the arc."""
        apex = np.asarray(self.apex, dtype=float)
        return [apex + local for local in self.local_pieces()]

    def local_pieces(self) -> list[np.ndarray]:
        """``pieces`` relative to the apex: the same four shapes (one per ``inward``) in every room."""
        r = CORNER_SIDE
        angles = np.deg2rad([180.0, 210.0, 240.0, 270.0])
        # Arc around (r, r) in the local frame where the free quadrant is +x, +y.
        arc = np.stack([r + r * np.cos(angles), r + r * np.sin(angles)], axis=1)
        sign = np.asarray(self.inward, dtype=float)
        return [np.array([(0.0, 0.0), arc[k], arc[k + 1]]) * sign for k in range(3)]

    def polygon(self) -> np.ndarray:
        """The whole filled region as one (non-convex) polygon, for rasterising."""
        pieces = self.pieces()
        return np.array([pieces[0][0], pieces[0][1], pieces[1][1], pieces[2][1], pieces[2][2]])


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle of allowed positions, before padding."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def padded(self, padding: float) -> Region:
        return Region(self.xmin + padding, self.xmax - padding, self.ymin + padding, self.ymax - padding)

    def sample(self, rng: np.random.Generator) -> tuple[float, float]:
        return float(rng.uniform(self.xmin, self.xmax)), float(rng.uniform(self.ymin, self.ymax))

    def polygon(self) -> np.ndarray:
        """The rectangle's corners (4, 2), counter-clockwise from (xmin, ymin)."""
        return np.array(
            [(self.xmin, self.ymin), (self.xmax, self.ymin), (self.xmax, self.ymax), (self.xmin, self.ymax)]
        )


@dataclass(frozen=True)
class LayoutGeometry:
    """One drawn instance of a layout: the room, its interior obstacles and where things may spawn."""

    name: str
    room_length: float
    room_width: float
    num_objects: int
    dividers: tuple[Box, ...]
    corners: tuple[Corner, ...]
    receptacle: tuple[float, float] | None
    robot_bounds: dict[str, float] = field(default_factory=dict)
    object_bounds: dict[str, float] = field(default_factory=dict)
    offsets: dict[str, float] = field(default_factory=dict)

    @property
    def room(self) -> Region:
        hl, hw = self.room_length / 2, self.room_width / 2
        return Region(-hl, hl, -hw, hw)

    def receptacle_polygon(self) -> np.ndarray | None:
        """The receptacle's square (4, 2), counter-clockwise; None without a receptacle."""
        if self.receptacle is None:
            return None
        rx, ry = self.receptacle
        h = RECEPTACLE_SIZE / 2
        return Region(rx - h, rx + h, ry - h, ry + h).polygon()

    def walls(self) -> tuple[Box, ...]:
        """The four room walls; their inner faces lie exactly on the room boundary."""
        length, width, t = self.room_length, self.room_width, WALL_THICKNESS
        return (
            Box((-(length / 2 + t / 2), 0.0), (t, width)),
            Box((length / 2 + t / 2, 0.0), (t, width)),
            Box((0.0, -(width / 2 + t / 2)), (length + 2 * t, t)),
            Box((0.0, width / 2 + t / 2), (length + 2 * t, t)),
        )

    def spawn_region(self, bounds: dict[str, float]) -> Region:
        room = self.room
        return Region(
            bounds.get("xmin", room.xmin),
            bounds.get("xmax", room.xmax),
            bounds.get("ymin", room.ymin),
            bounds.get("ymax", room.ymax),
        )

    def obstacle_polygons(self, include_walls: bool = True) -> list[np.ndarray]:
        """Every obstacle footprint as a world-frame polygon (walls, dividers, rounded corners)."""
        polys = [b.polygon() for b in (self.walls() if include_walls else ())]
        polys += [b.polygon() for b in self.dividers]
        polys += [c.polygon() for c in self.corners]
        return polys


def in_receptacle(xy: np.ndarray, receptacle: tuple[float, float]) -> np.ndarray:
    """Whether object centres count as inside the top-right receptacle: lower and left bounds only.

    See docs/behaviour.md#rooms-and-layouts.
    """
    margin = (RECEPTACLE_SIZE - OBJECT_SIZE) / 2
    xy = np.asarray(xy, dtype=float)
    return (xy[..., 0] > receptacle[0] - margin) & (xy[..., 1] > receptacle[1] - margin)


def room_corners(length: float, width: float, receptacle: tuple[float, float] | None) -> list[Corner]:
    """Rounded corners for the four room corners, except the one that holds the receptacle."""
    corners = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            apex = (sx * length / 2, sy * width / 2)
            if receptacle is not None:
                centre = (sx * (length / 2 - RECEPTACLE_SIZE / 2), sy * (width / 2 - RECEPTACLE_SIZE / 2))
                if math.dist(centre, receptacle) <= 1e-6:
                    continue
            corners.append(Corner(apex, (-sx, -sy)))
    return corners


LayoutBuilder = Callable[[np.random.Generator, bool], LayoutGeometry]
