"""Compiled kernels of the raycast camera (numba): the viewshed sweep over the polar grid and exact face distances.

One capture visits about 68 000 polar samples; as numpy array passes that costs some twenty temporaries of that size,
so the sweep runs here as one loop per azimuth instead. The semantics are those of
``sim_env.perception.raycast``'s module docstring; the kernels only decide *what* is seen and where the faces are.

``sim_env.jit.kernel`` caches the compiled code next to this file (or in numba's user cache, or a temporary
directory, when that is read-only), so only the first process on a machine pays the compilation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim_env.geometry.fixed_point import fill_points
from sim_env.jit import kernel


@kernel()
def _nearest_code(scene, x, y, border):
    """The scene code at map pixel (x, y) with OpenCV's INTER_NEAREST rounding and a constant border."""
    col = int(np.rint(x))
    row = int(np.rint(y))
    if row < 0 or col < 0 or row >= scene.shape[0] or col >= scene.shape[1]:
        return border
    return scene[row, col]


@kernel()
def _sweep(scene, along, left, elevation_by_code, code_height32, code_height, low, high, far_ceiling, min_height,
          ranges, steps, cos_h, sin_h, ppm, origin_x, origin_y, ex, ey, unit_x, unit_y, bisections,
          border):  # fmt: skip
    """Visibility of every polar sample from the camera, with refined front faces.

    Args:
        scene: (rows, cols) uint8 scene codes, SCENE_UPSAMPLE times finer than the maps.
        along, left: (A, M) float32 sample offsets from the eye's ground point in the camera's heading frame.
        elevation_by_code: (codes, M) float32 elevation angle of a code's top at each range.
        code_height32, code_height: (codes,) heights as float32 (sample heights) and float64 (face tests).
        low, high: (A,) float32 elevation limits of the frustum at each azimuth.
        far_ceiling: (A,) float32 highest elevation of the azimuth's far-plane points (-inf: none).
        min_height: (A, M) float32, the lowest top within the far plane.
        ranges, steps: (M,) float64 sample ranges and the step before each.
        cos_h, sin_h: float32 heading cosine and sine times the scene's pixels per metre ``ppm``.
        origin_x, origin_y: float32 map-pixel offsets of the eye.
        ex, ey: the eye's ground point (m); unit_x, unit_y: (A,) float64 world ray directions per azimuth.
        bisections: bisection steps of a face's range; border: the code outside the scene.

    Returns:
        reach (A, M) float32 running maximum elevation (inf once nothing farther can be seen); the seen
        samples' azimuth and range bins, codes and heights; a rises flag per seen sample (a front face) and the
        face range of each rise (m).
    """
    num_az, num_range = along.shape
    rows, cols = scene.shape
    reach = np.empty((num_az, num_range), np.float32)
    capacity = num_az * num_range
    k_seen = np.empty(capacity, np.int32)
    m_seen = np.empty(capacity, np.int32)
    codes = np.empty(capacity, np.uint8)
    heights = np.empty(capacity, np.float32)
    rises = np.empty(capacity, np.bool_)
    face = np.empty(capacity, np.float64)
    count = 0
    half_pi = np.float32(-np.pi / 2)
    for k in range(num_az):
        before = half_pi
        previous_height = np.float32(0.0)
        lo, hi = low[k], high[k]
        # Once the nearer samples rise above the frustum's top and every far-plane ray, nothing farther is seen.
        ceiling = max(hi, far_ceiling[k])
        for m in range(num_range):
            if before >= ceiling:
                reach[k, m:] = np.inf
                break
            a, b = along[k, m], left[k, m]
            code = _nearest_code(scene, a * cos_h - b * sin_h + origin_x, a * -sin_h - b * cos_h + origin_y, border)
            height = code_height32[code]
            elevation = elevation_by_code[code, m]
            top = elevation if elevation < hi else hi
            bottom = before if before > lo else lo
            if top > bottom and height >= min_height[k, m]:
                k_seen[count] = k
                m_seen[count] = m
                codes[count] = code
                heights[count] = height
                rise = m > 0 and height > previous_height
                rises[count] = rise
                if rise:  # bisect where the ray first meets a cell at least this tall
                    near, far = ranges[m] - steps[m], ranges[m]
                    for _ in range(bisections):
                        mid = (near + far) / 2
                        fx = np.float32(cols / 2 + (ex + unit_x[k] * mid) * ppm - 0.5)
                        fy = np.float32(rows / 2 - (ey + unit_y[k] * mid) * ppm - 0.5)
                        if code_height[_nearest_code(scene, fx, fy, border)] >= height:
                            far = mid
                        else:
                            near = mid
                    face[count] = far
                count += 1
            if elevation > before:
                before = elevation
            reach[k, m] = before
            previous_height = height
    return reach, k_seen[:count], m_seen[:count], codes[:count], heights[:count], rises[:count], face[:count]


@kernel()
def _wrapped_angle(y, x, reference):
    """Angle of (x, y) relative to ``reference``, in [-pi, pi)."""
    return (math.atan2(y, x) - reference + math.pi) % (2 * math.pi) - math.pi


@kernel()
def exact_faces(segments, ex, ey, ux, uy, estimate, tolerance):
    """Nearest outline edge within ``tolerance`` of each ray's estimated face distance.

    Each edge is tested only against the rays whose directions fall within the angle it spans from the eye (rays
    sorted by angle, two binary searches per edge); an edge spanning more than a half turn crosses the direction
    straight behind and is never in view.

    Args:
        segments: (S, 2, 2) world edges; ex, ey: the eye; ux, uy: (R,) unit ray directions;
        estimate, tolerance: (R,) metres.

    Returns:
        distances (R,) (the estimate where no edge qualifies), normals (R, 2) facing the eye (straight back where
        none) and the met edge's index (-1: none). On exact ties the later edge wins.
    """
    num_rays = len(ux)
    best = np.full(num_rays, np.inf)
    normal = np.empty((num_rays, 2))
    segment = np.full(num_rays, -1, np.int64)
    for r in range(num_rays):
        normal[r, 0] = -ux[r]
        normal[r, 1] = -uy[r]
    if num_rays == 0:
        return estimate.copy(), normal, segment
    reference = math.atan2(uy.mean(), ux.mean())
    rays = np.empty(num_rays)
    for r in range(num_rays):
        rays[r] = _wrapped_angle(uy[r], ux[r], reference)
    order = np.argsort(rays)
    rays_sorted = rays[order]
    for s in range(len(segments)):
        ax, ay = segments[s, 0, 0] - ex, segments[s, 0, 1] - ey
        bx, by = segments[s, 1, 0] - ex, segments[s, 1, 1] - ey
        angle_a, angle_b = _wrapped_angle(ay, ax, reference), _wrapped_angle(by, bx, reference)
        lo, hi = min(angle_a, angle_b), max(angle_a, angle_b)
        if hi - lo > math.pi:
            continue
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        for j in range(np.searchsorted(rays_sorted, lo - 1e-9), np.searchsorted(rays_sorted, hi + 1e-9, "right")):
            r = order[j]
            px, py = ux[r], uy[r]
            denom = px * dy - py * dx
            if abs(denom) <= 1e-12:
                continue
            t = (ax * dy - ay * dx) / denom
            if abs(t - estimate[r]) > tolerance[r] or t > best[r]:
                continue
            best[r] = t
            nx, ny = -dy / length, dx / length
            if nx * px + ny * py > 0:
                nx, ny = -nx, -ny
            normal[r, 0], normal[r, 1] = nx, ny
            segment[r] = s
    distances = np.where(np.isfinite(best), best, estimate)
    return distances, normal, segment


@kernel()
def _assemble_points(ex, ey, cos_h, sin_h, az_x, az_y, ranges, k_seen, m_seen, seen_layer, rises, face, normal,
                    segment, face_offset, spacing, max_gap, far_points, far_bin, far_range, far_elevation, reach,
                    far_layer, num_layers):  # fmt: skip
    """The capture's points grouped by layer (lowest first, each layer in the order below), and the layer bounds.

    In order: every seen sample at its range; every front face just in front of its exact face; points between
    neighbouring azimuths that meet the same edge far apart (a camera looking along a face at a grazing angle
    sees it with hundreds of pixels, but neighbouring azimuths meet it centimetres apart); the far-plane points
    of rays that pass everything nearer (written as unknown).

    Args:
        ex, ey: the eye's ground point; cos_h, sin_h: the heading; az_x, az_y: (A,) float32 ray directions.
        ranges: (M,) sample ranges; k_seen, m_seen, seen_layer: (N,) the seen samples' bins and layers.
        rises: (N,) front faces; face, normal, segment: (R,) refined face ranges, face normals and edges (-1:
            none) of the rises in order. face_offset, spacing, max_gap: metres.
        far_points: (F, 2) float32 far-plane points in the heading frame with their azimuth and range bins and
            elevations; reach: (A, M) the sweep's running maximum elevation; far_layer: their layer.
    """
    num_seen = len(k_seen)
    num_faces = len(face)
    # Face points, then the grazing fill between consecutive azimuths on the same edge (sorted by edge, azimuth).
    face_x = np.empty(num_faces)
    face_y = np.empty(num_faces)
    face_k = np.empty(num_faces, np.int64)
    face_layer = np.empty(num_faces, np.int64)
    r = 0
    for n in range(num_seen):
        if rises[n]:
            k = k_seen[n]
            ux, uy = np.float64(az_x[k]), np.float64(az_y[k])
            face_x[r] = ex + ux * face[r] + normal[r, 0] * face_offset
            face_y[r] = ey + uy * face[r] + normal[r, 1] * face_offset
            face_k[r] = k
            face_layer[r] = seen_layer[n]
            r += 1
    order = np.argsort((segment + 1) * (len(az_x) + 1) + face_k, kind="mergesort")
    # How many points go between each consecutive pair (0: not neighbouring azimuths on one edge, or no gap).
    fill_count = np.zeros(max(num_faces - 1, 0), np.int64)
    for q in range(num_faces - 1):
        a, b = order[q], order[q + 1]
        if segment[a] == segment[b] and segment[b] >= 0 and face_k[b] - face_k[a] == 1:
            gap = math.hypot(face_x[b] - face_x[a], face_y[b] - face_y[a])
            if spacing < gap < max_gap:
                fill_count[q] = math.ceil(gap / spacing) - 1
    extra = fill_count.sum()
    fill_x = np.empty(extra)
    fill_y = np.empty(extra)
    fill_layer = np.empty(extra, np.int64)
    e = 0
    for q in range(num_faces - 1):
        a, b, count = order[q], order[q + 1], fill_count[q]
        for t in range(count):
            step = (t + 1) / (count + 1)
            fill_x[e] = face_x[a] + (face_x[b] - face_x[a]) * step
            fill_y[e] = face_y[a] + (face_y[b] - face_y[a]) * step
            fill_layer[e] = face_layer[a]
            e += 1
    num_far = 0
    for f in range(len(far_bin)):
        if far_elevation[f] > reach[far_bin[f], far_range[f]]:
            num_far += 1
    # Counting sort by layer keeps each layer's points in the order above.
    counts = np.zeros(num_layers + 1, np.int64)
    for n in range(num_seen):
        counts[seen_layer[n] + 1] += 1
    for r in range(num_faces):
        counts[face_layer[r] + 1] += 1
    for e in range(extra):
        counts[fill_layer[e] + 1] += 1
    counts[far_layer + 1] += num_far
    bounds = np.cumsum(counts)
    cursor = bounds[:-1].copy()
    points = np.empty((bounds[-1], 2))
    for n in range(num_seen):
        u = ranges[m_seen[n]]
        k = k_seen[n]
        slot = cursor[seen_layer[n]]
        points[slot, 0] = ex + np.float64(az_x[k]) * u
        points[slot, 1] = ey + np.float64(az_y[k]) * u
        cursor[seen_layer[n]] += 1
    for r in range(num_faces):
        slot = cursor[face_layer[r]]
        points[slot, 0], points[slot, 1] = face_x[r], face_y[r]
        cursor[face_layer[r]] += 1
    for e in range(extra):
        slot = cursor[fill_layer[e]]
        points[slot, 0], points[slot, 1] = fill_x[e], fill_y[e]
        cursor[fill_layer[e]] += 1
    # Far-plane points in float32, as the heading-frame table is.
    ex32, ey32, c32, s32 = np.float32(ex), np.float32(ey), np.float32(cos_h), np.float32(sin_h)
    for f in range(len(far_bin)):
        if far_elevation[f] > reach[far_bin[f], far_range[f]]:
            slot = cursor[far_layer]
            a, b = far_points[f, 0], far_points[f, 1]
            points[slot, 0] = ex32 + a * c32 - b * s32
            points[slot, 1] = ey32 + a * s32 + b * c32
            cursor[far_layer] += 1
    return points, bounds


@kernel()
def moving_shapes(vertices, sizes, pixels_per_metre, rows, cols, shift):
    """Everything a capture needs of its moving polygons (back to back in ``vertices`` (N, 2) world metres, ``sizes``
    (P,) vertices each), in one call: their fixed-point fill points and restore boxes (``fixed_point.fill_points``)
    and their outline edges (N, 2, 2), each polygon's vertex k to k + 1, as ``raycast.polygons_edges`` lists them.
    """
    points, boxes = fill_points(vertices, sizes, pixels_per_metre, rows, cols, shift)
    edges = np.empty((len(vertices), 2, 2))
    start = 0
    for k in range(len(sizes)):
        stop = start + sizes[k]
        for v in range(start, stop):
            following = v + 1 if v + 1 < stop else start
            edges[v, 0, 0], edges[v, 0, 1] = vertices[v, 0], vertices[v, 1]
            edges[v, 1, 0], edges[v, 1, 1] = vertices[following, 0], vertices[following, 1]
        start = stop
    return points, boxes, edges


# -- the kernels' interface: their arguments grouped by what they describe ------------------------------------------
class FarPoints(NamedTuple):
    """Pixel rays that reach the far plane over open floor, in the camera's heading frame."""

    points: np.ndarray  # (F, 2) float32 ground offsets from the eye's ground point
    z: np.ndarray  # (F,) heights of the far-plane points
    azimuth_bin: np.ndarray  # (F,) the polar grid's azimuth of each
    range_bin: np.ndarray  # (F,) and its range bin
    elevation: np.ndarray  # (F,) float32 elevation angle from the camera


class PolarGrid(NamedTuple):
    """The polar sample grid around the camera (azimuth x range), fixed relative to the robot: built once."""

    along: np.ndarray  # (A, M) float32 sample offsets from the eye's ground point, along the heading
    left: np.ndarray  # (A, M) float32 and to its left
    elevation_by_code: np.ndarray  # (codes, M) float32 elevation angle of a code's top at each range
    low: np.ndarray  # (A,) float32 lowest elevation of the frustum at each azimuth
    high: np.ndarray  # (A,) float32 highest (the top row is horizontal)
    far_ceiling: np.ndarray  # (A,) float32 highest elevation of the azimuth's far-plane points (-inf: none)
    min_height: np.ndarray  # (A, M) float32 the lowest top within the far plane
    ranges: np.ndarray  # (M,) float64 sample ranges
    steps: np.ndarray  # (M,) float64 the step before each
    cos_az: np.ndarray  # (A,) float32 azimuths relative to the heading
    sin_az: np.ndarray  # (A,) float32
    far: FarPoints


class SceneRaster(NamedTuple):
    """The fine raster of scene codes the sweep samples, with each code's height."""

    codes: np.ndarray  # (rows, cols) uint8, finer than the maps
    pixels_per_metre: int
    code_height32: np.ndarray  # (codes,) float32 (sample heights)
    code_height: np.ndarray  # (codes,) float64 (face tests)
    border: int  # the code outside the raster


class Eye(NamedTuple):
    """The camera of one capture: its ground point (m), heading and the world direction of every azimuth."""

    x: float
    y: float
    cos_h: float
    sin_h: float
    ray_x: np.ndarray  # (A,) float32
    ray_y: np.ndarray  # (A,) float32


class Seen(NamedTuple):
    """The sweep's result: what each azimuth sees, nearest first."""

    reach: np.ndarray  # (A, M) float32 running maximum elevation (inf once nothing farther can be seen)
    azimuth_bin: np.ndarray  # (N,) of each seen sample
    range_bin: np.ndarray  # (N,)
    codes: np.ndarray  # (N,) its scene code
    heights: np.ndarray  # (N,)
    rises: np.ndarray  # (N,) whether it is a front face
    face_range: np.ndarray  # (R,) the face range of each rise (m)


class Faces(NamedTuple):
    """The front faces refined against the exact outline edges (``exact_faces``)."""

    range: np.ndarray  # (R,) metres along the ray
    normal: np.ndarray  # (R, 2) facing the eye
    segment: np.ndarray  # (R,) the edge met (-1: none)


class GrazingFill(NamedTuple):
    """Where face points go: in front of the face, and between azimuths that meet one edge far apart (m)."""

    face_offset: float
    spacing: float
    max_gap: float


def sweep(scene: SceneRaster, polar: PolarGrid, eye: Eye, bisections: int) -> Seen:
    """Visibility of every polar sample from the camera, with front faces refined by ``bisections`` steps."""
    ppm = scene.pixels_per_metre
    rows, cols = scene.codes.shape
    return Seen(*_sweep(
        scene.codes, polar.along, polar.left, polar.elevation_by_code, scene.code_height32, scene.code_height,
        polar.low, polar.high, polar.far_ceiling, polar.min_height, polar.ranges, polar.steps,
        np.float32(eye.cos_h * ppm), np.float32(eye.sin_h * ppm), ppm,
        np.float32(cols / 2 - 0.5 + eye.x * ppm), np.float32(rows / 2 - 0.5 - eye.y * ppm),  # OpenCV pixel centres
        float(eye.x), float(eye.y), eye.ray_x, eye.ray_y, bisections, scene.border,
    ))  # fmt: skip


def assemble_points(eye: Eye, polar: PolarGrid, seen: Seen, seen_layer: np.ndarray, faces: Faces, fill: GrazingFill,
                    far_layer: int, num_layers: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The capture's points grouped by layer (lowest first) and the layer bounds; see ``_assemble_points``."""
    far = polar.far
    return _assemble_points(
        float(eye.x), float(eye.y), eye.cos_h, eye.sin_h, eye.ray_x, eye.ray_y, polar.ranges, seen.azimuth_bin,
        seen.range_bin, seen_layer, seen.rises, faces.range, faces.normal, faces.segment, fill.face_offset,
        fill.spacing, fill.max_gap, far.points, far.azimuth_bin, far.range_bin, far.elevation, seen.reach, far_layer,
        num_layers,
    )  # fmt: skip
