"""The tiled visual meshes: same surfaces as the plain faces, tiles no larger than asked, wound outward."""

import numpy as np
import pytest

from sim_env.world.meshes import (
    TILE,
    mesh_file,
    tile_count,
    tiled_box_visual,
    tiled_rectangle,
    unit_tiled_box,
    unit_tiled_square,
)


def _triangles(vertices, indices) -> np.ndarray:
    return np.asarray(vertices)[np.asarray(indices).reshape(-1, 3)]  # (T, 3 corners, 3)


def _normals(tri: np.ndarray) -> np.ndarray:
    """Area-weighted normals (T, 3): half the cross product of two edges, counter-clockwise positive."""
    return 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def test_a_tiled_rectangle_covers_it_exactly_with_small_tiles_facing_u_cross_v():
    counts = (tile_count(3.8, 0.25), tile_count(3.3, 0.25))
    assert counts == (16, 14)
    vertices, indices = tiled_rectangle((-1.9, -1.65, 0.0), (3.8, 0.0, 0.0), (0.0, 3.3, 0.0), counts)
    tri = _triangles(vertices, indices)
    assert len(tri) == 2 * 16 * 14  # ceil(3.8 / 0.25) x ceil(3.3 / 0.25) tiles of two triangles
    normals = _normals(tri)
    assert np.allclose(normals[:, :2], 0) and np.all(normals[:, 2] > 0)
    assert normals[:, 2].sum() == pytest.approx(3.8 * 3.3)
    assert np.allclose(tri[..., 2], 0.0)
    assert tri[..., 0].min() == pytest.approx(-1.9) and tri[..., 0].max() == pytest.approx(1.9)
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1)
    assert edges.max() <= np.hypot(0.25, 0.25) + 1e-9


def test_tile_counts_round_up_and_never_reach_zero():
    assert tile_count(0.01) == 1
    assert tile_count(TILE) == 1
    assert tile_count(TILE * 1.01) == 2
    assert tile_count(1.0) == 4


def test_the_unit_square_faces_up():
    tri = _triangles(*unit_tiled_square((3, 2)))
    assert len(tri) == 12
    assert np.all(_normals(tri)[:, 2] > 0)
    assert _normals(tri)[:, 2].sum() == pytest.approx(4.0)


def test_a_tiled_box_has_the_surface_of_the_box_with_every_face_wound_outward():
    half = np.array([1.2, 0.005, 0.05])
    path, scale = tiled_box_visual(half)
    assert scale == tuple(half)
    vertices, indices = unit_tiled_box((tile_count(2.4), 1, 1))
    assert len(indices) // 3 == 2 * (2 * 10 * 1 + 2 * 1 * 1 + 2 * 1 * 10)
    tri = _triangles(vertices, indices) * half  # scaled as PyBullet scales the mesh
    assert np.all(np.abs(tri) <= half + 1e-12)
    on_surface = np.isclose(np.abs(tri), half).any(axis=-1)
    assert on_surface.all()
    normals = _normals(tri)
    centres = tri.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", normals, centres) > 0)  # outward: the origin is inside
    area = np.linalg.norm(normals, axis=1).sum()
    hx, hy, hz = 2 * half
    assert area == pytest.approx(2 * (hx * hy + hy * hz + hx * hz))


def test_mesh_files_are_written_once_per_geometry():
    vertices, indices = unit_tiled_square((2, 2))
    first = mesh_file(vertices, indices)
    assert mesh_file(vertices, indices) == first
    with open(first) as f:
        lines = f.read().splitlines()
    assert sum(line.startswith("v ") for line in lines) == len(vertices)
    assert sum(line.startswith("f ") for line in lines) == len(indices) // 3


def test_walls_of_different_lengths_with_the_same_tile_counts_share_a_file():
    assert tiled_box_visual((1.0, 0.005, 0.05))[0] == tiled_box_visual((0.9, 0.005, 0.05))[0]
    assert tiled_box_visual((1.0, 0.005, 0.05))[0] != tiled_box_visual((0.5, 0.005, 0.05))[0]
