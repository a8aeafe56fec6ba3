"""The six room layouts of the paper, each a builder drawing its random offsets.

See docs/behaviour.md#rooms-and-layouts.
"""

from __future__ import annotations

import numpy as np

from sim_env.layouts.base import (
    DIVIDER_THICKNESS,
    OPENING,
    RECEPTACLE_SIZE,
    Box,
    Corner,
    LayoutBuilder,
    LayoutGeometry,
    room_corners,
)
from sim_env.registry import Registry

LAYOUTS: Registry[LayoutBuilder] = Registry("layout")

SMALL = (1.0, 0.5, 10)
LARGE = (1.0, 1.0, 20)


def _receptacle(length: float, width: float, has_receptacle: bool) -> tuple[float, float] | None:
    if not has_receptacle:
        return None
    return (length / 2 - RECEPTACLE_SIZE / 2, width / 2 - RECEPTACLE_SIZE / 2)


def _empty(name: str, size: tuple[float, float, int]) -> LayoutBuilder:
    def build(rng: np.random.Generator, has_receptacle: bool) -> LayoutGeometry:
        length, width, n = size
        receptacle = _receptacle(length, width, has_receptacle)
        return LayoutGeometry(name, length, width, n, (), tuple(room_corners(length, width, receptacle)), receptacle)

    return build


def small_divider(rng: np.random.Generator, has_receptacle: bool) -> LayoutGeometry:
    """A divider across the middle with 0.16 m openings at both long walls; robots right, objects left."""
    length, width, n = SMALL
    x_off = float(rng.uniform(-0.1, 0.1))
    receptacle = _receptacle(length, width, has_receptacle)
    divider = Box((x_off, 0.0), (DIVIDER_THICKNESS, width - 2 * 0.16))
    half = DIVIDER_THICKNESS / 2
    return LayoutGeometry(
        "small_divider", length, width, n, (divider,), tuple(room_corners(length, width, receptacle)), receptacle,
        robot_bounds={"xmin": x_off + half}, object_bounds={"xmax": x_off - half}, offsets={"x_off": x_off},
    )  # fmt: skip


def _wall_with_doors(name: str, thickness: float, y_range: float) -> LayoutBuilder:
    """A wall of three dividers across the room leaving two 0.18 m doors; robots above, objects below."""

    def build(rng: np.random.Generator, has_receptacle: bool) -> LayoutGeometry:
        length, width, n = LARGE
        x_off = float(rng.uniform(-0.05, 0.05))
        y_off = float(rng.uniform(-y_range, y_range))
        receptacle = _receptacle(length, width, has_receptacle)
        t = (length + OPENING) / 6 + x_off
        outer = length / 2 - t - OPENING / 2
        middle = 2 * (t - OPENING / 2)
        dividers = (
            Box((-(length / 2 - outer / 2), y_off), (outer, thickness)),
            Box((0.0, y_off), (middle, thickness)),
            Box((length / 2 - outer / 2, y_off), (outer, thickness)),
        )
        half = thickness / 2
        junctions = [Corner((sx * length / 2, y_off + sy * half), (-sx, sy)) for sx in (-1, 1) for sy in (-1, 1)]
        corners = tuple(room_corners(length, width, receptacle) + junctions)
        return LayoutGeometry(
            name, length, width, n, dividers, corners, receptacle,
            robot_bounds={"ymin": y_off + half}, object_bounds={"ymax": y_off - half},
            offsets={"x_off": x_off, "y_off": y_off, "door_x": t},
        )  # fmt: skip

    return build


def large_rooms(rng: np.random.Generator, has_receptacle: bool) -> LayoutGeometry:
    """Four quadrant rooms joined by 0.18 m gaps at all four walls."""
    length, width, n = LARGE
    x_off = float(rng.uniform(-0.05, 0.05))
    y_off = float(rng.uniform(-0.05, 0.05))
    receptacle = _receptacle(length, width, has_receptacle)
    half = DIVIDER_THICKNESS / 2
    top_lo, top_hi = y_off + half, width / 2 - OPENING
    bottom_lo, bottom_hi = -width / 2 + OPENING, y_off - half
    dividers = (
        Box((0.0, y_off), (length - 2 * OPENING, DIVIDER_THICKNESS)),
        Box((x_off, (top_lo + top_hi) / 2), (DIVIDER_THICKNESS, top_hi - top_lo)),
        Box((x_off, (bottom_lo + bottom_hi) / 2), (DIVIDER_THICKNESS, bottom_hi - bottom_lo)),
    )
    junctions = [Corner((x_off + sx * half, y_off + sy * half), (sx, sy)) for sx in (-1, 1) for sy in (-1, 1)]
    corners = tuple(room_corners(length, width, receptacle) + junctions)
    return LayoutGeometry(
        "large_rooms", length, width, n, dividers, corners, receptacle, offsets={"x_off": x_off, "y_off": y_off}
    )


LAYOUTS.register("small_empty", _empty("small_empty", SMALL))
LAYOUTS.register("small_divider", small_divider)
LAYOUTS.register("large_empty", _empty("large_empty", LARGE))
LAYOUTS.register("large_doors", _wall_with_doors("large_doors", DIVIDER_THICKNESS, 0.1))
LAYOUTS.register("large_tunnels", _wall_with_doors("large_tunnels", 0.25, 0.05))
LAYOUTS.register("large_rooms", large_rooms)
