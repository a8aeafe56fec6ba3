"""Intention encodings as pure functions on tiny grids, with exact expected values.

See docs/behaviour.md#intention-encodings.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_env.geometry.grid import MapGrid
from sim_env.intention import (
    binary_map,
    circle_map,
    line_map,
    nonspatial_values,
    ramp_map,
    remaining_path,
    spatial_channels,
    travelled_path,
)

TINY = MapGrid(1.0, 0.5, pixels_per_metre=10)  # 20 x 26 px; the world origin sits at pixel corner (10, 13)
L_PATH = np.array([(0.0, 0.0), (0.3, 0.0), (0.3, 0.2)])


def test_tiny_grid_geometry():
    assert TINY.shape == (20, 26)
    assert TINY.world_to_pixel((0.0, 0.0)) == (10, 13)


def test_ramp_falls_one_per_metre_along_a_straight_path():
    image = ramp_map([np.array([(0.0, 0.0), (0.5, 0.0)])], TINY, thickness=1)
    np.testing.assert_allclose(image[10, 13:19], [1.0, 0.9, 0.8, 0.7, 0.6, 0.5], atol=1e-6)
    assert np.count_nonzero(image) == 6


def test_ramp_follows_the_path_across_segments_and_drops_shared_pixels():
    image = ramp_map([L_PATH], TINY, thickness=1)
    np.testing.assert_allclose(image[10, 13:17], [1.0, 0.9, 0.8, 0.7], atol=1e-6)
    np.testing.assert_allclose(image[[9, 8], 16], [0.6, 0.5], atol=1e-6)
    assert np.count_nonzero(image) == 6


def test_ramp_is_not_normalised_and_clips_at_zero():
    long = np.array([(-0.4, 0.0), (0.4, 0.0), (0.4, 0.2), (-0.4, 0.2)])  # 1.8 m
    image = ramp_map([long], TINY, thickness=1)
    assert image.max() == pytest.approx(1.0)
    assert image.min() == 0.0
    assert image[8, 13 - 4] == 0.0  # the end of the path is more than 1 m away
    short = ramp_map([np.array([(0.0, 0.0), (0.29, 0.0)])], MapGrid(1.0, 1.0), thickness=1)
    assert short[short > 0].min() == pytest.approx(0.71, abs=0.011)  # reference: a 0.29 m path ends at 0.713


def test_default_thickness_is_three_pixels_wide():
    image = ramp_map([np.array([(0.0, 0.0), (0.5, 0.0)])], TINY)
    column = image[:, 15]
    # Grey dilation by the plus shape: above and below the line the pixel's value, on it the larger neighbour's.
    np.testing.assert_allclose(column[9:12], [0.8, 0.9, 0.8], atol=1e-6)
    assert column[8] == 0.0 and column[12] == 0.0
    # The plus-shaped element extends the line by one pixel at each end.
    assert image[10, 12] == pytest.approx(1.0) and image[9, 12] == 0.0


def test_binary_is_on_along_the_path_and_off_elsewhere():
    image = binary_map([L_PATH], TINY, thickness=1)
    assert set(np.unique(image)) == {0.0, 1.0}
    assert np.count_nonzero(image) == 6
    assert image[10, 13] == 1.0 and image[8, 16] == 1.0


def test_line_ignores_the_path():
    image = line_map([L_PATH], TINY, thickness=1)
    assert image[10, 14] == 0.0 or image[10, 15] == 0.0  # no longer along the first leg to (0.3, 0)
    assert image[10, 13] == 1.0 and image[8, 16] == 1.0
    assert np.count_nonzero(image) == 4  # the Bresenham line from (10, 13) to (8, 16)


def test_circle_is_a_five_pixel_cross_at_the_target():
    image = circle_map([L_PATH], TINY)
    assert np.count_nonzero(image) == 5
    assert image[8, 16] == 1.0 and image[7, 16] == 1.0 and image[8, 17] == 1.0 and image[7, 17] == 0.0


def test_max_combines_several_senders():
    a = np.array([(0.0, 0.0), (0.5, 0.0)])
    b = np.array([(0.5, 0.0), (0.0, 0.0)])
    image = ramp_map([a, b], TINY, thickness=1)
    np.testing.assert_allclose(image[10, 13:19], [1.0, 0.9, 0.8, 0.8, 0.9, 1.0], atol=1e-6)


def test_remaining_and_travelled_parts_split_at_the_sender():
    np.testing.assert_allclose(remaining_path(L_PATH, (0.1, 0.01)), [(0.1, 0.01), (0.3, 0.0), (0.3, 0.2)])
    np.testing.assert_allclose(remaining_path(L_PATH, (0.3, 0.1)), [(0.3, 0.1), (0.3, 0.2)])
    np.testing.assert_allclose(travelled_path(L_PATH, (0.3, 0.1)), [(0.3, 0.1), (0.3, 0.0), (0.0, 0.0)])
    np.testing.assert_allclose(travelled_path(L_PATH, (0.1, 0.0)), [(0.1, 0.0), (0.0, 0.0)])


def test_history_is_a_ramp_behind_the_sender():
    history = ramp_map([travelled_path(L_PATH, (0.3, 0.2))], TINY, thickness=1)
    assert history[8, 16] == pytest.approx(1.0)  # at the sender
    assert history[10, 13] == pytest.approx(0.5)  # the start, 0.5 m of path behind


def test_spatial_channels_one_dot_per_agent_and_zero_when_idle():
    maps = spatial_channels([np.array([0.3, 0.2]), None], TINY)
    assert len(maps) == 2
    assert np.count_nonzero(maps[0]) == 5 and maps[0][8, 16] == 1.0
    assert not maps[1].any()


def test_nonspatial_values_in_the_receivers_frame():
    values = nonspatial_values((0.0, 0.0, np.pi / 2), [np.array([0.1, 0.2]), None])
    np.testing.assert_allclose(values, [0.025 * 0.1, 0.025 * 0.2, 0.0, 0.0], atol=1e-7)


def _skimage_path_into(image: np.ndarray, grid: MapGrid, path: np.ndarray, scale: float, constant) -> None:
    """The rasterisation the compiled kernel replaces: skimage's Bresenham line and np.linspace per segment."""
    from skimage.draw import line

    i, j = grid.world_to_pixel(path)
    pixels = np.stack([np.atleast_1d(i), np.atleast_1d(j)], axis=1)
    start = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1) * scale)])
    for k in range(len(path) - 1):
        rr, cc = line(*pixels[k], *pixels[k + 1])
        values = (
            np.linspace(1 - start[k], 1 - start[k + 1], len(rr)) if constant is None else np.full(len(rr), constant)
        )
        if k != len(path) - 2:
            rr, cc, values = rr[:-1], cc[:-1], values[:-1]
        np.maximum.at(image, (rr, cc), np.clip(values, 0.0, 1.0).astype(np.float32))


def test_compiled_path_rasteriser_matches_skimage_lines_and_linspace_values():
    from sim_env.intention.encodings import _ramp_into

    grid = MapGrid(1.2, 1.2, 96)
    rng = np.random.default_rng(0)
    for trial in range(400):
        reach = 1.2 if trial % 4 == 0 else 0.6  # some vertices beyond the grid: their cells clip to its border
        path = rng.uniform(-reach, reach, (int(rng.integers(1, 6)), 2))
        if trial % 7 == 0 and len(path) > 1:
            path[1] = path[0]  # a zero-length segment
        scale, constant = float(rng.choice([0.5, 1.0, 2.0])), (None if trial % 3 else 0.7)
        background = rng.uniform(0, 1, grid.shape).astype(np.float32) * (trial % 5 == 0)
        expected, actual = background.copy(), background.copy()
        _skimage_path_into(expected, grid, path, scale, constant)
        _ramp_into(actual, grid, path, scale, constant)
        np.testing.assert_array_equal(actual, expected)


def _numpy_nearest_segment(path: np.ndarray, position: np.ndarray) -> int:
    """The formulation the compiled kernel replaces: every segment's closest point at once, later ones win ties."""
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", position - a, ab) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * ab - position, axis=1)
    return int(len(dist) - 1 - np.argmin(dist[::-1]))


def test_compiled_path_split_matches_the_numpy_formulation():
    from sim_env.intention.kernels import nearest_segment

    rng = np.random.default_rng(1)
    for trial in range(2000):
        path = rng.uniform(-0.6, 0.6, (int(rng.integers(2, 8)), 2)).astype(np.float32).astype(np.float64)
        if trial % 5 == 0:
            path[1] = path[0]  # a zero-length segment
        on_vertex = trial % 7 == 0  # on a vertex: two segments tie
        position = path[int(rng.integers(len(path)))].copy() if on_vertex else rng.uniform(-0.7, 0.7, 2)
        assert nearest_segment(path, *position) == _numpy_nearest_segment(path, position)


def test_thickening_around_the_drawn_pixels_equals_dilating_the_whole_map():
    import cv2
    from skimage.morphology import disk

    grid = MapGrid(1.2, 1.2, 96)
    rng = np.random.default_rng(2)
    for trial in range(150):
        reach = 1.0 if trial % 3 == 0 else 0.6  # some vertices beyond the grid, drawn on its border
        paths = [rng.uniform(-reach, reach, (int(rng.integers(2, 6)), 2)) for _ in range(int(rng.integers(0, 4)))]
        thickness = int(rng.integers(2, 4))
        kernel = disk(thickness - 1).astype(np.uint8)
        for encode in (ramp_map, binary_map, circle_map):
            thin = encode(paths, grid, thickness=1)
            np.testing.assert_array_equal(encode(paths, grid, thickness=thickness), cv2.dilate(thin, kernel))
