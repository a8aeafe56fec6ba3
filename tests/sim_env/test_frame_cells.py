"""The compiled and batched cell passes equal the numpy expressions they replaced, bit for bit."""

import numpy as np
import pybullet as p
import pytest

import sim_env
from sim_env.geometry.cells import CameraRays, frame_cells


def _numpy_frame_cells(buffer, seg, spec, eye, forward, right, up, classes, grid):
    """The rendered camera's numpy path: points from depth, classes by body id, the highest point per cell."""
    depth = spec.far * spec.near / (spec.far - (spec.far - spec.near) * buffer)
    tu, tv = spec.flat_tangents
    points = np.empty((len(depth), 3), np.float32)
    for axis in range(3):
        points[:, axis] = eye[axis] + depth * (forward[axis] + tu * right[axis] + tv * up[axis])
    index = np.clip(seg + 1, 0, len(classes.values) - 1)
    index[seg + 1 >= len(classes.values)] = 0
    values, obstacle = classes.values[index], classes.obstacle[index]
    far = (seg < 0) | (depth >= spec.far * 0.9999)
    values = np.where(far, 0.0, values).astype(np.float32)
    obstacle = obstacle & ~far
    i, j = grid.world_to_pixel(points[:, :2])
    cells = i * grid.shape[1] + j
    # Highest point per cell, the later pixel on equal heights: sort by (cell, height, pixel), keep each cell's last.
    order = np.lexsort((np.arange(len(cells)), points[:, 2], cells))
    last = order[np.r_[cells[order][1:] != cells[order][:-1], True]]
    return cells[last], values[last], obstacle[last]


@pytest.mark.parametrize("layout", ["small_divider", "large_doors"])
def test_frame_cells_match_the_numpy_path_on_rendered_frames(layout):
    env = sim_env.parallel_env(team="lifting_4", layout=layout, camera="render")
    env.reset(seed=5)
    sim = env.unwrapped.sim
    spec, grid, classes = sim.camera.spec, sim.grid, sim.camera.classes
    seen = 0
    try:
        for robot in sim.robots:
            x, y, h = robot.pose()
            for turn in (0.0, 2.1, 4.2):
                eye, forward, right, up = spec.frame((x, y, h + turn))
                view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())
                image = p.getCameraImage(spec.width_px, spec.height_px, view, spec.projection,
                                         renderer=p.ER_TINY_RENDERER, physicsClientId=sim.world.client)  # fmt: skip
                buffer = np.ascontiguousarray(image[3], np.float32).ravel()
                seg = np.ascontiguousarray(image[4], np.int32).ravel()
                seg[::997] = len(classes.values) + 3  # ids past the table read as unknown
                tu, tv = spec.flat_tangents
                got = frame_cells(buffer, seg, CameraRays(eye, forward, right, up, tu, tv, spec.near, spec.far),
                                  classes, grid)  # fmt: skip
                want = _numpy_frame_cells(buffer, seg, spec, eye, forward, right, up, classes, grid)
                for a, b in zip(got, want, strict=True):
                    np.testing.assert_array_equal(a, b)
                assert got[1].dtype == np.float32 and got[2].dtype == bool
                seen += len(got[0])
        assert seen > 5000
    finally:
        env.close()


def test_points_to_cells_equals_world_to_pixel():
    from sim_env.geometry.cells import points_to_cells
    from sim_env.geometry.grid import MapGrid

    grid = MapGrid(1.0, 0.5)
    rng = np.random.default_rng(0)
    points = rng.uniform(-2.0, 2.0, size=(5000, 2))  # some beyond the array: clipped as world_to_pixel clips
    i, j = grid.world_to_pixel(points)
    rows, cols = grid.shape
    np.testing.assert_array_equal(points_to_cells(points, rows, cols, float(grid.pixels_per_metre)), i * cols + j)


def _numpy_cv_points(grid, xy: np.ndarray) -> np.ndarray:
    """The numpy formulation the fixed-point kernels must equal: pixel centres at integers, 1/16 px steps."""
    rows, cols = grid.shape
    ppm = grid.pixels_per_metre
    offset = np.array([cols / 2 - 0.5, rows / 2 - 0.5])
    return np.rint((np.asarray(xy, np.float64) * np.array([ppm, -ppm], np.float64) + offset) * 16).astype(np.int32)


def _numpy_fill_points(grid, polygon: np.ndarray) -> np.ndarray:
    """... each coordinate nudged one step toward the polygon's vertex mean."""
    pts = _numpy_cv_points(grid, polygon)
    return pts + np.sign(pts.mean(axis=-2, keepdims=True) - pts).astype(np.int32)


def test_moving_shapes_kernel_equals_the_per_polygon_fill_points_boxes_and_edges():
    from sim_env.geometry.grid import MapGrid
    from sim_env.geometry.raster import SHIFT, to_cv_fill_points
    from sim_env.perception.raycast import polygons_edges
    from sim_env.perception.viewshed import moving_shapes

    grid = MapGrid(1.0, 1.0, 288)
    rows, cols = grid.shape
    rng = np.random.default_rng(1)
    for trial in range(60):
        reach = 0.8 if trial % 4 == 0 else 0.5  # some polygons past the raster: their boxes clip to its border
        polygons = [rng.uniform(-reach, reach, size=(int(rng.integers(3, 25)), 2))
                    for _ in range(int(rng.integers(1, 6)))]  # fmt: skip
        sizes = np.array([len(poly) for poly in polygons])
        points, boxes, edges = moving_shapes(np.concatenate(polygons), sizes, float(grid.pixels_per_metre), rows,
                                             cols, SHIFT)  # fmt: skip
        np.testing.assert_array_equal(edges, polygons_edges(polygons))
        for poly, part, box in zip(polygons, np.split(points, np.cumsum(sizes)[:-1]), boxes, strict=True):
            expected = _numpy_fill_points(grid, poly)
            np.testing.assert_array_equal(to_cv_fill_points(grid, poly), expected)
            np.testing.assert_array_equal(part, expected)
            low, high = expected.min(axis=0) >> SHIFT, expected.max(axis=0) >> SHIFT
            r0, r1 = np.clip([low[1] - 1, high[1] + 2], 0, rows)
            c0, c1 = np.clip([low[0] - 1, high[0] + 2], 0, cols)
            assert box.tolist() == [r0, r1, c0, c1]


def test_compiled_fixed_points_equal_to_cv_points():
    from sim_env.geometry.fixed_point import cv_points
    from sim_env.geometry.grid import MapGrid
    from sim_env.geometry.raster import SHIFT, to_cv_fill_points, to_cv_points

    rng = np.random.default_rng(2)
    for grid in (MapGrid(1.0, 0.5, 96), MapGrid(1.0, 1.0, 768)):
        xy = rng.uniform(-0.8, 0.8, size=(500, 2))
        xy[:50] = np.round(xy[:50] * 96 * 32) / (96 * 32)  # on fixed-point steps: rint's ties
        rows, cols = grid.shape
        expected = _numpy_cv_points(grid, xy)
        np.testing.assert_array_equal(to_cv_points(grid, xy), expected)
        np.testing.assert_array_equal(to_cv_points(grid, xy[:6].reshape(2, 3, 2)), expected[:6].reshape(2, 3, 2))
        quads = xy[:400].reshape(100, 4, 2)  # a batch of polygons, each nudged toward its own mean
        np.testing.assert_array_equal(to_cv_fill_points(grid, quads), _numpy_fill_points(grid, quads))
        np.testing.assert_array_equal(cv_points(xy, float(grid.pixels_per_metre), rows, cols, SHIFT), expected)
