"""Intention encodings (docs/behaviour.md#intention-encodings): pure functions of (paths, grid) -> global float32 maps.

The maps are drawn in the global frame of a ``MapGrid`` and cropped like every other
channel. ``thickness`` follows the reference: lines are grey-dilated by a disk of radius ``thickness - 1`` (the
default 2 gives the 3 x 3 plus shape, so lines come out 3 px wide).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import cv2
import numpy as np

from sim_env.errors import InvalidArgumentError
from sim_env.geometry.grid import MapGrid, disk
from sim_env.intention.kernels import draw_ramp_path
from sim_env.registry import Registry

NONSPATIAL_SCALE = 0.025


@lru_cache(maxsize=8)
def _kernel(radius: int) -> np.ndarray:
    return disk(radius)


Box = tuple[int, int, int, int]  # first row, last row, first column, last column (inclusive)
EMPTY_BOX: Box = (2**31, -1, 2**31, -1)


def _union(a: Box, b: Box) -> Box:
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def _thicken(image: np.ndarray, thickness: int, box: Box) -> np.ndarray:
    """Grey-dilate by a disk of radius ``thickness - 1`` in place, around ``box``, which holds every non-zero pixel
    (the rest stays zero, and values are never negative, so the result is the whole image's dilation)."""
    if thickness <= 1:
        return image
    radius = thickness - 1
    if box[1] < box[0]:  # nothing drawn
        return image
    rows, cols = image.shape
    r0, r1 = max(box[0] - radius, 0), min(box[1] + radius + 1, rows)
    c0, c1 = max(box[2] - radius, 0), min(box[3] + radius + 1, cols)
    image[r0:r1, c0:c1] = cv2.dilate(image[r0:r1, c0:c1], _kernel(radius))
    return image


def _pixels(grid: MapGrid, points: np.ndarray) -> np.ndarray:
    i, j = grid.world_to_pixel(np.asarray(points, dtype=np.float64))
    return np.stack([np.atleast_1d(i), np.atleast_1d(j)], axis=1)


def _ramp_into(image: np.ndarray, grid: MapGrid, path: np.ndarray, scale: float, constant: float | None) -> Box:
    """Rasterise one path: a Bresenham line per segment, values falling 1 per metre (``scale``) along the path.

    Each segment's last pixel is left to the next segment (except on the last one); pixels are max-combined.
    With ``constant`` the whole path gets that value instead (the binary encoding). ``image`` has the grid's shape.
    Returns the box holding the drawn pixels.
    """
    path = np.ascontiguousarray(path, dtype=np.float64)
    if image.shape != grid.shape:
        raise InvalidArgumentError(f"image shape {image.shape} does not match the grid shape {grid.shape}")
    return draw_ramp_path(image, path, float(scale), 0.0 if constant is None else float(constant),
                          constant is not None, grid.pixels_per_metre)  # fmt: skip


def ramp_map(paths: Sequence[np.ndarray], grid: MapGrid, scale: float = 1.0, thickness: int = 2) -> np.ndarray:
    """The method's spatial intention map: 1 at each sender, minus ``scale`` per metre along its path, clipped at 0."""
    image, box = np.zeros(grid.shape, np.float32), EMPTY_BOX
    for path in paths:
        box = _union(box, _ramp_into(image, grid, path, scale, None))
    return _thicken(image, thickness, box)


def binary_map(paths: Sequence[np.ndarray], grid: MapGrid, value: float = 1.0, thickness: int = 2) -> np.ndarray:
    """The same paths at a constant value."""
    image, box = np.zeros(grid.shape, np.float32), EMPTY_BOX
    for path in paths:
        box = _union(box, _ramp_into(image, grid, path, 1.0, value))
    return _thicken(image, thickness, box)


def line_map(paths: Sequence[np.ndarray], grid: MapGrid, value: float = 1.0, thickness: int = 2) -> np.ndarray:
    """A straight line from each sender to its selected point, ignoring the path in between."""
    return binary_map([np.asarray(p)[[0, -1]] for p in paths], grid, value, thickness)


def circle_map(paths: Sequence[np.ndarray], grid: MapGrid, value: float = 1.0, thickness: int = 2) -> np.ndarray:
    """A dot at each sender's selected point (a 5-pixel cross with the default thickness); no path."""
    image, box = np.zeros(grid.shape, np.float32), EMPTY_BOX
    if len(paths):
        pix = _pixels(grid, np.array([np.asarray(p)[-1] for p in paths]))
        image[pix[:, 0], pix[:, 1]] = value
        box = (int(pix[:, 0].min()), int(pix[:, 0].max()), int(pix[:, 1].min()), int(pix[:, 1].max()))
    return _thicken(image, thickness, box)


def age_map(paths: Sequence[np.ndarray], ages: Sequence[int], grid: MapGrid, scale_ticks: int,
            thickness: int = 2) -> np.ndarray:  # fmt: skip
    """Each path drawn at its message's age, ``min(age / scale_ticks, 1)``; where paths overlap the older shows.

    A fresh message (age 0) draws nothing here: the intention map beside it says where its path is.
    """
    image = np.zeros(grid.shape, np.float32)
    for path, age in zip(paths, ages, strict=True):
        value = min(float(age) / scale_ticks, 1.0)
        if value > 0:
            np.maximum(image, binary_map([path], grid, value, thickness), out=image)
    return image


def spatial_channels(targets: Sequence[np.ndarray | None], grid: MapGrid, thickness: int = 2) -> list[np.ndarray]:
    """One map per other agent (closest first): a dot at its selected point, or all zeros when it is idle."""
    return [circle_map([] if t is None else [np.asarray(t)[None]], grid, 1.0, thickness) for t in targets]


def nonspatial_values(pose: tuple[float, float, float], targets: Sequence[np.ndarray | None],
                      scale: float = NONSPATIAL_SCALE) -> np.ndarray:  # fmt: skip
    """(2 * n,) constants: each other agent's selected point in the receiver's frame (right, forward) x ``scale``.

    Idle agents give (0, 0).
    """
    x, y, h = pose
    out = np.zeros(2 * len(targets), np.float32)
    for k, t in enumerate(targets):
        if t is None:
            continue
        dx, dy = float(t[0]) - x, float(t[1]) - y
        d = np.hypot(dx, dy)
        theta = h - np.arctan2(dy, dx)
        out[2 * k], out[2 * k + 1] = scale * d * np.sin(theta), scale * d * np.cos(theta)
    return out


PATH_ENCODINGS: Registry[Callable] = Registry("intention encoding")
for _name, _encoding in (("ramp", ramp_map), ("binary", binary_map), ("line", line_map), ("circle", circle_map)):
    PATH_ENCODINGS.register(_name, _encoding)
