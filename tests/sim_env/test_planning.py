"""Tests for the map grid, the configuration spaces and the shortest-path planner."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
from skimage.draw import line
from skimage.morphology import disk

from sim_env.errors import NoFreeSpaceError
from sim_env.geometry.grid import MapGrid
from sim_env.planning.planner import PathPlanner

PPM = 96
SMALL = MapGrid(1.0, 0.5)
LARGE = MapGrid(1.0, 1.0)
LIFT_RADIUS = 0.0596  # 5 px inflation
PUSH_RADIUS = 0.0640  # 6 px inflation


def empty(grid: MapGrid) -> np.ndarray:
    return np.zeros(grid.shape, dtype=np.uint8)


def centre_xy(grid: MapGrid, i: int, j: int) -> np.ndarray:
    return grid.pixel_to_world(i, j)


def true_extent(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(first row, last row, first col, last col) of the True cells."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return rows[0], rows[-1], cols[0], cols[-1]


def segment_free(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    rr, cc = line(int(a[0]), int(a[1]), int(b[0]), int(b[1]))
    return bool(free[rr, cc].all())


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


# --- grid ---------------------------------------------------------------------------------------------------------


def test_grid_shapes():
    assert SMALL.shape == (184, 232)
    assert LARGE.shape == (232, 232)


def test_world_to_pixel_origin_and_corners():
    assert SMALL.world_to_pixel((0.0, 0.0)) == (92, 116)
    assert LARGE.world_to_pixel((0.0, 0.0)) == (116, 116)
    eps = 1e-9
    corners = np.array([[-0.5, 0.25], [0.5 - eps, 0.25], [-0.5, -0.25 + eps], [0.5 - eps, -0.25 + eps]])
    i, j = SMALL.world_to_pixel(corners)
    np.testing.assert_array_equal(i, [68, 68, 115, 115])
    np.testing.assert_array_equal(j, [68, 163, 68, 163])


def test_world_to_pixel_clips_to_array():
    i, j = SMALL.world_to_pixel(np.array([[-10.0, 10.0], [10.0, -10.0]]))
    np.testing.assert_array_equal(i, [0, 183])
    np.testing.assert_array_equal(j, [0, 231])


def test_pixel_world_round_trip_within_half_pixel():
    xy = np.random.default_rng(0).uniform(-0.5, 0.5, size=(500, 2))
    back = LARGE.pixel_to_world(*LARGE.world_to_pixel(xy))
    assert back.shape == xy.shape
    assert np.abs(back - xy).max() <= 0.5 / PPM + 1e-12
    # Pixel centres map back to their own pixel.
    i, j = LARGE.world_to_pixel(back)
    np.testing.assert_array_equal(LARGE.pixel_to_world(i, j), back)


@pytest.mark.parametrize(
    ("grid", "inset", "extent"),
    [
        (SMALL, 0.0, (68, 115, 68, 163)),
        (LARGE, 0.0, (68, 163, 68, 163)),
        (SMALL, 0.03, (70, 113, 70, 161)),
        (LARGE, 0.03, (70, 161, 70, 161)),
    ],
)
def test_room_mask_extents(grid, inset, extent):
    mask = grid.room_mask(inset)
    assert mask.shape == grid.shape and mask.dtype == bool
    assert true_extent(mask) == extent
    r0, r1, c0, c1 = extent
    assert mask.sum() == (r1 - r0 + 1) * (c1 - c0 + 1)  # a full rectangle


def test_room_mask_sizes_in_pixels():
    assert SMALL.room_mask(0.03).sum() == 44 * 92
    assert LARGE.room_mask(0.03).sum() == 92 * 92
    assert SMALL.room_mask(0.0).sum() == 48 * 96
    rows, cols = SMALL.room_slice
    assert (rows.start, rows.stop, cols.start, cols.stop) == (68, 116, 68, 164)


# --- configuration spaces -----------------------------------------------------------------------------------------


def test_disk_is_scikit_images_disk():
    from sim_env.geometry.grid import disk as our_disk

    for radius in range(41):
        np.testing.assert_array_equal(our_disk(radius), disk(radius).astype(np.uint8))
    for bad in (-1, 2.0, True):
        with pytest.raises(ValueError, match="non-negative integer"):
            our_disk(bad)


@pytest.mark.parametrize(("radius", "radius_px"), [(0.0596, 5), (0.0640, 6), (0.0649, 6)])
def test_cspace_inflates_a_single_pixel_by_a_disk(radius, radius_px):
    occ = empty(LARGE)
    occ[116, 116] = 1
    planner = PathPlanner(LARGE, occ, radius)
    blocked = LARGE.room_mask(0.03) & ~planner.free
    r = radius_px
    np.testing.assert_array_equal(blocked[116 - r : 117 + r, 116 - r : 117 + r], disk(r).astype(bool))
    assert blocked.sum() == disk(r).sum()
    thin_blocked = LARGE.room_mask(0.03) & ~planner.thin_free
    np.testing.assert_array_equal(thin_blocked[113:120, 113:120], disk(3).astype(bool))
    assert thin_blocked.sum() == disk(3).sum()


def test_cspaces_stay_inside_room_mask_and_are_read_only():
    planner = PathPlanner(SMALL, empty(SMALL), LIFT_RADIUS)
    np.testing.assert_array_equal(planner.free, SMALL.room_mask(0.03))
    np.testing.assert_array_equal(planner.thin_free, SMALL.room_mask(0.03))
    with pytest.raises(ValueError):
        planner.free[100, 100] = False


def test_bool_and_uint8_occupancy_agree():
    occ = empty(SMALL)
    occ[90:95, 100:130] = 1
    a = PathPlanner(SMALL, occ, PUSH_RADIUS)
    b = PathPlanner(SMALL, occ.astype(bool), PUSH_RADIUS)
    np.testing.assert_array_equal(a.free, b.free)
    np.testing.assert_array_equal(a.thin_free, b.thin_free)


def test_wrong_occupancy_shape_is_rejected():
    with pytest.raises(ValueError):
        PathPlanner(SMALL, empty(LARGE), LIFT_RADIUS)


# --- snapping -----------------------------------------------------------------------------------------------------


def test_snap_moves_a_source_inside_an_obstacle_to_the_nearest_free_cell():
    occ = empty(LARGE)
    occ[100:131, 96:121] = 1
    planner = PathPlanner(LARGE, occ, LIFT_RADIUS)
    source = (118, 110)
    assert not planner.free[source]
    snapped = planner.snap(centre_xy(LARGE, *source))
    assert planner.free[snapped]
    free_cells = np.argwhere(planner.free)
    best = np.sqrt(((free_cells - source) ** 2).sum(axis=1)).min()
    assert math.dist(snapped, source) == pytest.approx(best)


def test_snap_of_a_free_cell_is_itself():
    planner = PathPlanner(LARGE, empty(LARGE), LIFT_RADIUS)
    assert planner.snap(centre_xy(LARGE, 100, 120)) == (100, 120)


def test_no_free_cell_raises():
    planner = PathPlanner(SMALL, np.ones(SMALL.shape, dtype=np.uint8), LIFT_RADIUS)
    with pytest.raises(NoFreeSpaceError):
        planner.distance_image((0.0, 0.0))


# --- distances ----------------------------------------------------------------------------------------------------


def test_straight_and_diagonal_distances_are_exact():
    planner = PathPlanner(LARGE, empty(LARGE), LIFT_RADIUS)
    assert planner.distance(centre_xy(LARGE, 116, 100), centre_xy(LARGE, 116, 110)) == pytest.approx(10 / PPM)
    assert planner.distance(centre_xy(LARGE, 100, 100), centre_xy(LARGE, 110, 110)) == pytest.approx(
        10 * math.sqrt(2) / PPM, rel=1e-6
    )
    assert planner.distance((0.1, 0.1), (0.1, 0.1)) == 0.0


def test_distance_image_is_inf_off_the_cspace_and_cached():
    occ = empty(SMALL)
    occ[80:100, 110:120] = 1
    planner = PathPlanner(SMALL, occ, LIFT_RADIUS)
    source = centre_xy(SMALL, 92, 140)
    image = planner.distance_image(source)
    assert image.shape == SMALL.shape and image.dtype == np.float32
    np.testing.assert_array_equal(np.isfinite(image), planner.free)  # the free space here is connected
    # Same snapped cell -> same array object; it is read-only so sharing it is safe.
    assert planner.distance_image(source) is image
    assert planner.distance_image(source + 0.3 / PPM) is image
    assert planner.distance_image(source + 1.0 / PPM) is not image
    with pytest.raises(ValueError):
        image[0, 0] = 0.0


def wall_with_gap(grid: MapGrid, gap_cols: slice | None) -> np.ndarray:
    """A horizontal wall across the whole room at y = 0, with an optional gap."""
    occ = empty(grid)
    i = grid.world_to_pixel((0.0, 0.0))[0]
    occ[i - 2 : i + 3, :] = 1
    if gap_cols is not None:
        occ[i - 2 : i + 3, gap_cols] = 0
    return occ


def test_wall_with_gap_forces_path_through_gap():
    gap = slice(130, 150)  # 20 px gap, 10 px wide after the 5 px inflation on each side
    planner = PathPlanner(LARGE, wall_with_gap(LARGE, gap), LIFT_RADIUS)
    source, target = centre_xy(LARGE, 90, 90), centre_xy(LARGE, 142, 90)
    path = planner.shortest_path(source, target)
    assert len(path) > 2
    np.testing.assert_array_equal(path[0], source)
    np.testing.assert_array_equal(path[-1], target)
    # Every segment between the (snapped) waypoints is free in the c-space.
    i, j = LARGE.world_to_pixel(path)
    assert planner.snap(source) == (i[0], j[0]) and planner.snap(target) == (i[-1], j[-1])
    for a, b in pairwise(zip(i, j, strict=True)):
        assert segment_free(planner.free, a, b)
    # The path crosses the wall row inside the gap.
    wall_row = LARGE.world_to_pixel((0.0, 0.0))[0]
    crossing = [k for k in range(len(path) - 1) if (i[k] - wall_row) * (i[k + 1] - wall_row) <= 0]
    for k in crossing:
        rr, cc = line(i[k], j[k], i[k + 1], j[k + 1])
        assert np.all((cc[rr == wall_row] >= gap.start) & (cc[rr == wall_row] < gap.stop))
    straight = float(np.linalg.norm(target - source))
    distance = planner.distance(source, target)
    assert straight < distance < np.inf
    assert path_length(path) <= distance + 1e-6  # simplification only shortens the dense path


def test_unreachable_target_gives_inf_and_straight_fallback():
    planner = PathPlanner(LARGE, wall_with_gap(LARGE, None), LIFT_RADIUS)
    source, target = np.array([-0.2, 0.3]), np.array([0.2, -0.3])
    assert planner.distance(source, target) == np.inf
    assert np.isinf(planner.distance_image(source)[LARGE.world_to_pixel(target)])
    np.testing.assert_array_equal(planner.shortest_path(source, target), [source, target])


# --- straight-line shortcut ---------------------------------------------------------------------------------------


def test_shortcut_in_empty_room():
    planner = PathPlanner(SMALL, empty(SMALL), PUSH_RADIUS)
    source, target = np.array([-0.4, 0.2]), np.array([0.4, -0.2])
    np.testing.assert_array_equal(planner.shortest_path(source, target), [source, target])


def test_shortcut_is_not_taken_through_an_obstacle():
    occ = empty(SMALL)
    occ[80:105, 114:118] = 1
    planner = PathPlanner(SMALL, occ, PUSH_RADIUS)
    path = planner.shortest_path((-0.3, 0.0), (0.3, 0.0))
    assert len(path) > 2


def test_shortcut_never_leaves_the_room():
    # The target lies beyond the top wall. The straight line from the source to it is clear of the
    # obstacle, but the shortcut must not be taken: the route goes to the snapped target inside the room,
    # which the obstacle hides from the source.
    occ = empty(LARGE)
    occ[LARGE.world_to_pixel((0.0, 0.44))[0] : LARGE.world_to_pixel((0.0, 0.34))[0], 111:122] = 1
    planner = PathPlanner(LARGE, occ, LIFT_RADIUS)
    source, target = np.array([-0.3, 0.3]), np.array([0.3, 0.9])
    assert not planner.thin_free[LARGE.world_to_pixel(target)]
    path = planner.shortest_path(source, target)
    assert len(path) > 2
    np.testing.assert_array_equal(path[-1], target)
    i, j = LARGE.world_to_pixel(path[1:-1])
    assert planner.free[i, j].all()


def test_thin_cspace_excludes_outside_of_room_even_unobserved():
    planner = PathPlanner(LARGE, empty(LARGE), LIFT_RADIUS)
    assert not (planner.thin_free & ~LARGE.room_mask(0.03)).any()


def test_random_maps_give_free_simplified_paths():
    rng = np.random.default_rng(7)
    for _ in range(40):
        occ = empty(LARGE)
        for _ in range(rng.integers(1, 10)):
            (r, c), (h, w) = rng.integers(68, 164, 2), rng.integers(2, 20, 2)
            occ[r : r + h, c : c + w] = 1
        planner = PathPlanner(LARGE, occ, rng.choice([LIFT_RADIUS, PUSH_RADIUS]))
        source, target = rng.uniform(-0.5, 0.5, (2, 2))
        path = planner.shortest_path(source, target)
        np.testing.assert_array_equal(path[[0, -1]], [source, target])
        if len(path) == 2:
            continue
        pixels = [planner.snap(source), *zip(*LARGE.world_to_pixel(path[1:-1]), strict=True), planner.snap(target)]
        for a, b in pairwise(pixels):
            assert segment_free(planner.free, a, b) and segment_free(planner.free, b, a)
        # Shortcutting only shortens the dense path; the exact ends add their offsets from the snapped cells.
        ends = [np.linalg.norm(xy - LARGE.pixel_to_world(*planner.snap(xy))) for xy in (source, target)]
        assert path_length(path) <= planner.distance(source, target) + sum(ends) + 1e-5


def test_grid_search_distances_equal_scipys_dijkstra_bit_for_bit():
    from scipy.sparse.csgraph import dijkstra

    from benchmarks.bench_paths import grid_graph  # the planner's graph as scipy needs it
    from sim_env.planning.grid_search import NO_PREDECESSOR, grid_shortest_paths

    rng = np.random.default_rng(0)
    for _ in range(150):
        h, w = rng.integers(5, 60, size=2)
        free = rng.random((h, w)) > rng.uniform(0.0, 0.6)
        if not free.any():
            continue
        source = int(rng.choice(np.flatnonzero(free)))
        dist, pred = grid_shortest_paths(free, source // w, source % w)
        expected = dijkstra(grid_graph(free), directed=True, indices=source)
        np.testing.assert_array_equal(dist.ravel(), expected)
        # Every predecessor is a free neighbour one exact step closer to the source.
        flat = dist.ravel()
        for v in np.flatnonzero(np.isfinite(flat)):
            u = pred[v]
            if v == source:
                assert u == NO_PREDECESSOR
                continue
            (ui, uj), (vi, vj) = divmod(int(u), w), divmod(int(v), w)
            assert max(abs(ui - vi), abs(uj - vj)) == 1 and free[ui, uj]
            step = math.sqrt(2) if ui != vi and uj != vj else 1.0
            assert flat[u] + step == flat[v]
        assert np.all(pred[~np.isfinite(flat)] == NO_PREDECESSOR)


def _sparse_planners(rng: np.random.Generator, count: int, points: int):
    """``count`` planners per grid on random sparse occupancy, each with scipy's whole-grid nearest-free transform
    and ``points`` random points in the room with their cells: (grid, planner, nearest, xy, i, j)."""
    from scipy.ndimage import distance_transform_edt

    for grid in (SMALL, LARGE):
        for _ in range(count):
            occupancy = (rng.random(grid.shape) > rng.uniform(0.97, 0.995)).astype(np.uint8)
            planner = PathPlanner(grid, occupancy, LIFT_RADIUS)
            nearest = distance_transform_edt(~planner.free, return_distances=False, return_indices=True)
            xy = rng.uniform(-0.5, 0.5, size=(points, 2)) * (grid.room_length, grid.room_width)
            yield (grid, planner, nearest, xy, *grid.world_to_pixel(xy))


def test_snapping_in_the_room_matches_the_whole_grid_transform():
    for grid, planner, nearest, xy, i, j in _sparse_planners(np.random.default_rng(3), 20, 300):
        si, sj = planner.snap_many(xy)
        np.testing.assert_array_equal(si, nearest[0, i, j])
        np.testing.assert_array_equal(sj, nearest[1, i, j])
        assert planner.snap(tuple(xy[0])) == (nearest[0, i[0], j[0]], nearest[1, i[0], j[0]])
        outside = np.array([[2.0, 2.0], [-1.5, 0.1]])  # beyond the room: the whole grid's transform
        oi, oj = grid.world_to_pixel(outside)
        np.testing.assert_array_equal(planner.snap_many(outside)[0], nearest[0, oi, oj])


def test_line_is_free_walks_skimages_line():
    from sim_env.planning.grid_search import line_is_free

    rng = np.random.default_rng(4)
    free = rng.random((40, 50)) > 0.08
    for _ in range(3000):
        r0, r1 = rng.integers(0, 40, size=2)
        c0, c1 = rng.integers(0, 50, size=2)
        assert line_is_free(free, r0, c0, r1, c1) == bool(free[line(r0, c0, r1, c1)].all())


def test_segment_ends_outside_the_grid_are_rejected():
    from sim_env.planning.planner import segment_is_free

    with pytest.raises(ValueError, match="inside the 4 x 4 grid"):
        segment_is_free(np.ones((4, 4), bool), (0, 0), (4, 1))


def test_windowed_nearest_free_cell_is_the_transforms_even_among_equally_near_cells():
    from scipy.ndimage import distance_transform_edt

    from sim_env.planning.planner import nearest_free_in_window

    rng = np.random.default_rng(5)
    checked = 0
    for trial in range(120):
        shape = (int(rng.integers(4, 40)), int(rng.integers(4, 40)))
        if trial % 2:  # free cells on a lattice: many blocked cells have several equally near free cells
            step = int(rng.integers(2, 7))
            free = np.zeros(shape, bool)
            free[rng.integers(step) :: step, rng.integers(step) :: step] = True
        else:
            free = rng.random(shape) < rng.uniform(0.02, 0.3)
        if not free.any():
            assert nearest_free_in_window(free, 0, 0, (0, *shape[:1], 0, shape[1])) is None
            continue
        nearest = distance_transform_edt(~free, return_distances=False, return_indices=True)
        for i, j in zip(*np.nonzero(~free), strict=True):
            half = int(rng.integers(1, 8))
            got = nearest_free_in_window(free, int(i), int(j), (0, shape[0], 0, shape[1]), half)
            assert got == (nearest[0, i, j], nearest[1, i, j])
            checked += 1
    assert checked > 5000


def test_snapping_a_few_blocked_points_matches_the_whole_grid_transform():
    for grid, planner, nearest, xy, i, j in _sparse_planners(np.random.default_rng(6), 10, 40):
        blocked = ~planner.free[i, j]
        assert blocked.any()
        for k in np.flatnonzero(blocked):  # one at a time, through windows
            assert planner.snap(tuple(xy[k])) == (nearest[0, i[k], j[k]], nearest[1, i[k], j[k]])
        few = xy[np.flatnonzero(blocked)[:3].tolist() + np.flatnonzero(~blocked)[:3].tolist()]
        fi, fj = grid.world_to_pixel(few)
        si, sj = planner.snap_many(few)  # a small batch: windows too
        np.testing.assert_array_equal(si, nearest[0, fi, fj])
        np.testing.assert_array_equal(sj, nearest[1, fi, fj])


def test_predecessor_path_follows_the_search_back_to_its_source():
    from sim_env.planning.grid_search import grid_shortest_paths, predecessor_path

    rng = np.random.default_rng(7)
    for _ in range(30):
        h, w = int(rng.integers(5, 40)), int(rng.integers(5, 40))
        free = rng.random((h, w)) > 0.25
        cells = np.flatnonzero(free)
        source, target = rng.choice(cells, 2)
        dist, pred = grid_shortest_paths(free, source // w, source % w)
        if not np.isfinite(dist.flat[target]):
            continue
        chain, node = [target], target
        while pred[node] >= 0:
            node = pred[node]
            chain.append(node)
        expected = [(n // w + 3, n % w + 5) for n in chain[::-1]]  # a region starting at row 3, column 5
        assert predecessor_path(pred, int(target), w, 3, 5).tolist() == [list(c) for c in expected]
        assert chain[-1] == source


def test_the_three_world_to_cell_conversions_agree():
    from sim_env.geometry.grid import cell_index

    rng = np.random.default_rng(3)
    points = np.concatenate([rng.uniform(-1.5, 1.5, (500, 2)),  # beyond the array too: clipped alike
                             np.array([[0.0, 0.0], [1 / 96, -1 / 96], [0.5, 0.25]])])  # fmt: skip
    rows, cols = LARGE.shape
    i, j = LARGE.world_to_pixel(points)
    for (x, y), a, b in zip(points, i, j, strict=True):
        assert cell_index(x, y, rows, cols, LARGE.pixels_per_metre) == LARGE.cell((x, y)) == (a, b)
