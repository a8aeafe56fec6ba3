"""The global overhead map grid: its size and the world <-> pixel conversions.

World frame: origin at the room centre, x along the room length, y along the room width, z up.
Pixel frame: row i grows downwards (towards -y), column j grows to the right (towards +x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from sim_env.errors import InvalidArgumentError
from sim_env.jit import kernel

# A world point: an array whose last axis is (x, y), or a single (x, y) pair.
XY = np.ndarray | tuple[float, float]

# Tolerance for float artefacts such as 0.94 * 96 = 90.23999999999999 before rounding up.
_ROUND_EPS = 1e-9


def round_up_to_even(value: float) -> int:
    """Smallest even integer >= value (sizes must be even so the room centre lies on a pixel corner)."""
    n = math.ceil(value - _ROUND_EPS)
    return n + (n % 2)


@kernel()
def cell_index(x, y, rows, cols, pixels_per_metre):
    """(row, col) of the map cell holding the world point (x, y), clipped to a rows x cols array.

    The one world-to-cell formula, for compiled code (the raycast camera's points, the rendered frames, the
    intention paths); ``MapGrid.world_to_pixel`` and ``MapGrid.cell`` are the same arithmetic for numpy arrays and
    Python floats, and a test holds the three equal.
    """
    i = min(max(math.floor(rows / 2 - y * pixels_per_metre), 0), rows - 1)
    j = min(max(math.floor(cols / 2 + x * pixels_per_metre), 0), cols - 1)
    return i, j


@dataclass(frozen=True)
class MapGrid:
    """One global overhead map grid covering the room plus sqrt(2) m of padding.

    The padding lets a robot-centred 1 m x 1 m crop, rotated to any heading, stay inside the array.
    """

    room_length: float
    room_width: float
    pixels_per_metre: int = 96

    @cached_property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the map arrays."""
        ppm = self.pixels_per_metre
        pad = math.sqrt(2) * ppm
        return round_up_to_even(self.room_width * ppm + pad), round_up_to_even(self.room_length * ppm + pad)

    def world_to_pixel(self, xy: XY) -> tuple[np.ndarray, np.ndarray]:
        """Integer (i, j) indices of the cells holding the points xy (..., 2), clipped to the array.

        A single pair gives numpy integer scalars.
        """
        if isinstance(xy, tuple) and len(xy) == 2:  # the common single point: no arrays (this runs every step)
            i, j = self.cell(xy)
            return np.intp(i), np.intp(j)
        rows, cols = self.shape
        ppm = self.pixels_per_metre
        xy = np.asarray(xy, dtype=np.float64)
        i = np.floor(rows / 2 - xy[..., 1] * ppm).astype(np.intp)
        j = np.floor(cols / 2 + xy[..., 0] * ppm).astype(np.intp)
        # minimum/maximum rather than clip, which is several times slower on small integer arrays;
        # `[()]` turns 0-d results (single pair) into scalars and leaves arrays as they are.
        return np.minimum(np.maximum(i, 0), rows - 1)[()], np.minimum(np.maximum(j, 0), cols - 1)[()]

    def cell(self, xy: tuple[float, float]) -> tuple[int, int]:
        """``world_to_pixel`` of one (x, y) pair as Python ints, without numpy (for per-call hot paths)."""
        rows, cols = self.shape
        ppm = self.pixels_per_metre
        i = min(max(math.floor(rows / 2 - xy[1] * ppm), 0), rows - 1)
        j = min(max(math.floor(cols / 2 + xy[0] * ppm), 0), cols - 1)
        return i, j

    def pixel_to_world(self, i: np.ndarray | int, j: np.ndarray | int) -> np.ndarray:
        """World xy (..., 2) of the centres of cells (i, j)."""
        rows, cols = self.shape
        ppm = self.pixels_per_metre
        x = (np.asarray(j, dtype=np.float64) + 0.5 - cols / 2) / ppm
        y = (rows / 2 - (np.asarray(i, dtype=np.float64) + 0.5)) / ppm
        return np.stack(np.broadcast_arrays(x, y), axis=-1)

    def room_bounds(self, inset: float = 0.0) -> tuple[slice, slice]:
        """(row slice, col slice) of the room shrunk by `inset` metres per side, centred in the grid."""
        rows, cols = self.shape
        ppm = self.pixels_per_metre
        height = round_up_to_even((self.room_width - 2 * inset) * ppm)
        width = round_up_to_even((self.room_length - 2 * inset) * ppm)
        r0, c0 = (rows - height) // 2, (cols - width) // 2
        return slice(r0, r0 + height), slice(c0, c0 + width)

    @property
    def room_slice(self) -> tuple[slice, slice]:
        """Bounding box of the room itself (inset 0); everything free lies inside it."""
        return self.room_bounds(0.0)

    def room_mask(self, inset: float = 0.0) -> np.ndarray:
        """Read-only bool (rows, cols) mask, True inside the room shrunk by `inset` metres per side."""
        return _room_mask(self, float(inset))


@lru_cache(maxsize=64)
def _room_mask(grid: MapGrid, inset: float) -> np.ndarray:
    """Cached mask; planners are rebuilt at every map update and should not pay for it again."""
    mask = np.zeros(grid.shape, dtype=bool)
    mask[grid.room_bounds(inset)] = True
    mask.setflags(write=False)
    return mask


def disk(radius: int) -> np.ndarray:
    """The Euclidean disk of ``radius`` cells, a (2r + 1) x (2r + 1) uint8 mask: 1 where dx^2 + dy^2 <= r^2.

    The structuring element of the configuration spaces and of the intention lines' thickening (the same mask as
    scikit-image's ``morphology.disk``, which the tests hold it to).
    """
    if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 0:
        raise InvalidArgumentError(f"disk radius must be a non-negative integer, got {radius!r}")
    offsets = np.arange(-radius, radius + 1)
    return (offsets[:, None] ** 2 + offsets[None, :] ** 2 <= radius**2).astype(np.uint8)
