"""Visual triangle meshes of the static scene, and the OBJ files PyBullet loads them from.

TinyRenderer tests every pixel of a triangle's screen-space bounding box, so a floor drawn as two room-sized
triangles costs a full-screen scan per triangle and frame. Splitting flat faces into tiles keeps those boxes tight
(about 20 % of a 277 x 156 render on ``small_empty``) and changes no depth or class pixel: the tiles lie in the
same planes.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import tempfile

import numpy as np

TILE = 0.25  # metres; 0.15 to 0.4 m render within noise of each other, 1 m and 5 cm are slower

Vertices = list[tuple[float, float, float]]


def tile_count(length: float, tile: float = TILE) -> int:
    """Tiles along an edge of ``length`` metres so that none is longer than ``tile``."""
    return max(1, math.ceil(length / tile - 1e-9))


def tiled_rectangle(origin, u, v, counts: tuple[int, int]) -> tuple[Vertices, list[int]]:
    """The flat rectangle ``origin + a u + b v`` (a, b in [0, 1]) split into ``counts`` = (along u, along v) tiles.

    Triangles wind counter-clockwise seen from the side ``u x v`` points to.
    """
    origin, u, v = (np.asarray(a, dtype=np.float64) for a in (origin, u, v))
    nu, nv = counts
    a = np.linspace(0.0, 1.0, nu + 1)
    b = np.linspace(0.0, 1.0, nv + 1)
    points = origin + a[None, :, None] * u + b[:, None, None] * v  # (nv + 1, nu + 1, 3)
    vertices = [tuple(float(c) for c in point) for point in points.reshape(-1, 3)]
    corner = (np.arange(nv)[:, None] * (nu + 1) + np.arange(nu)[None, :]).ravel()
    lower, right, upper, upper_right = corner, corner + 1, corner + nu + 1, corner + nu + 2
    triangles = np.stack([lower, right, upper_right, lower, upper_right, upper], axis=1)
    return vertices, triangles.ravel().tolist()


def unit_tiled_square(counts: tuple[int, int]) -> tuple[Vertices, list[int]]:
    """The square [-1, 1]^2 at z = 0, facing up, in ``counts`` = (along x, along y) tiles."""
    return tiled_rectangle((-1.0, -1.0, 0.0), (2.0, 0.0, 0.0), (0.0, 2.0, 0.0), counts)


def unit_tiled_box(counts: tuple[int, int, int]) -> tuple[Vertices, list[int]]:
    """The six faces of the cube [-1, 1]^3, ``counts[k]`` tiles along axis k, every face wound outward."""
    vertices: Vertices = []
    indices: list[int] = []
    for axis in range(3):
        first, second = (axis + 1) % 3, (axis + 2) % 3  # (first x second) points along +axis
        for sign in (1.0, -1.0):
            u, v = np.zeros(3), np.zeros(3)
            u[first], v[second] = 2.0, 2.0
            face_counts = (counts[first], counts[second])
            if sign < 0:  # swapped edges flip the winding, so the face points along -axis
                u, v, face_counts = v, u, face_counts[::-1]
            centre = np.zeros(3)
            centre[axis] = sign
            face_vertices, face_indices = tiled_rectangle(centre - u / 2 - v / 2, u, v, face_counts)
            indices += [len(vertices) + i for i in face_indices]
            vertices += face_vertices
    return vertices, indices


def tiled_box_visual(half, tile: float = TILE) -> tuple[str, tuple[float, float, float]]:
    """(OBJ file, mesh scale) drawing a box of half-extents ``half`` with tiles of at most ``tile`` metres.

    The file holds a unit cube and PyBullet scales it, so rooms with random wall lengths share a handful of files.
    """
    counts = tuple(tile_count(2 * h, tile) for h in half)
    return mesh_file(*unit_tiled_box(counts)), tuple(float(h) for h in half)


def tiled_square_visual(half_x: float, half_y: float, tile: float = TILE) -> tuple[str, tuple[float, float, float]]:
    """(OBJ file, mesh scale) drawing the upward-facing rectangle of half-sizes (half_x, half_y) at z = 0."""
    counts = (tile_count(2 * half_x, tile), tile_count(2 * half_y, tile))
    return mesh_file(*unit_tiled_square(counts)), (float(half_x), float(half_y), 1.0)


def prism_indices() -> list[int]:
    """Triangles of a triangular prism whose vertices alternate bottom/top per corner, in both windings.

    Both windings make the visual mesh two-sided, so renderers that cull back faces still draw every side.
    """
    # vertices: 0, 1 = corner a (bottom, top); 2, 3 = corner b; 4, 5 = corner c
    one_side = [0, 4, 2, 1, 3, 5, 0, 2, 3, 0, 3, 1, 2, 4, 5, 2, 5, 3, 4, 0, 1, 4, 1, 5]
    other_side = [v for k in range(0, len(one_side), 3) for v in reversed(one_side[k : k + 3])]
    return one_side + other_side


_MESH_DIR: tempfile.TemporaryDirectory | None = None
_MESH_NUMBERS = itertools.count()  # file names are never reused, even after the cache evicts a geometry


@functools.lru_cache(maxsize=256)
def _cached_mesh_file(vertices: tuple[tuple[float, float, float], ...], indices: tuple[int, ...]) -> str:
    global _MESH_DIR
    if _MESH_DIR is None:  # one folder per process, removed when the interpreter exits
        _MESH_DIR = tempfile.TemporaryDirectory(prefix="sim_env_meshes_")
    path = os.path.join(_MESH_DIR.name, f"mesh_{next(_MESH_NUMBERS)}.obj")
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in zip(indices[::3], indices[1::3], indices[2::3], strict=True)]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def mesh_file(vertices, indices) -> str:
    """An OBJ file of a triangle mesh, written once per process and geometry.

    PyBullet keeps the memory of meshes given as vertex lists after ``resetSimulation`` (about 24 KB per reset for
    the 21 rounded-corner pieces of ``large_doors``: 10 KB of visual shapes, 14 KB of collision hulls), but not of
    meshes loaded from files. Only the visual shapes use files: a collision hull loaded from a file makes different
    contacts than the one the reference builds from the vertices.
    """
    return _cached_mesh_file(tuple(tuple(float(c) for c in v) for v in vertices), tuple(int(i) for i in indices))
