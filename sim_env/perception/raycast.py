"""A fast camera for the 2.5-D scene: visibility by a viewshed sweep instead of rendering (``camera="raycast"``).

Everything in the rooms stands on a flat floor as a vertical extrusion (walls and dividers 0.1 m, objects 0.044 m,
robots 0.07 m), so what a camera pixel sees is decided in the vertical plane of its azimuth. The scene is sampled on
a polar grid around the camera (azimuth x range, fixed relative to the robot, so all geometry is precomputed);
along each azimuth a sample is seen when some ray of the camera's frustum passes above everything nearer and meets
it: the rays between the largest elevation angle of the nearer samples and this sample's own top. The seen samples
become the points of a ``LayeredCapture``, with the rendered camera's classes; a test
holds the resulting maps against the rendered path on every layout.

This module prepares the scene (a fine raster of the static layout with the moving shapes drawn in, and the exact
outline edges) and the tables of the polar grid; the per-sample loops run compiled in
``sim_env.perception.viewshed``.
"""

from __future__ import annotations

import math
from functools import cached_property, lru_cache

import cv2
import numpy as np

from sim_env.geometry.classes import FLOOR, OBJECT, OBSTACLE, RECEPTACLE, UNKNOWN
from sim_env.geometry.grid import MapGrid
from sim_env.geometry.raster import SHIFT
from sim_env.layouts.base import OBJECT_HALF, OBJECT_SIZE, WALL_HEIGHT
from sim_env.perception import viewshed
from sim_env.perception.camera import CameraSpec, LayeredCapture
from sim_env.perception.scene import SceneView, SeenRobot
from sim_env.perception.scene_shapes import object_polygons, paint_layout
from sim_env.perception.viewshed import Eye, Faces, FarPoints, GrazingFill, PolarGrid, SceneRaster
from sim_env.robots.spec import (
    BACKPACK_OFFSET,
    BACKPACK_RADIUS,
    BASE_HEIGHT,
    CARRY_HEIGHT,
    HALF_WIDTH,
    HEIGHT,
    TOP_LENGTH,
    RobotSpec,
)

# Scene codes, in the order a frame writes them (the reference keeps each cell's highest point of a frame).
CODE_FLOOR, CODE_RECEPTACLE, CODE_ROBOT_BASE, CODE_OBJECT, CODE_ROBOT, CODE_CARRIED, CODE_OBSTACLE = range(7)
# Robots are as tall as the camera; a hair more makes the horizontal top rows hit them, as they do when rendered.
# The front of a robot's base is lower than its body; a carried object rides above the camera's height.
CODE_HEIGHT = np.array([0.0, 0.0, BASE_HEIGHT, OBJECT_SIZE, HEIGHT + 1e-4, CARRY_HEIGHT + OBJECT_HALF, WALL_HEIGHT])
CODE_VALUE = np.array([FLOOR, RECEPTACLE, UNKNOWN, OBJECT, UNKNOWN, OBJECT, OBSTACLE], np.float32)
CODE_IS_OBSTACLE = np.array([False, False, False, False, False, False, True])
CODES_BY_HEIGHT = [int(k) for k in np.argsort(CODE_HEIGHT, kind="stable")]
# The layers a capture writes, lowest first: the codes by height, with the far-plane points (unknown) rising above
# the floor and the receptacle but below everything else.
_LAYER_CODES = [*CODES_BY_HEIGHT[: CODES_BY_HEIGHT.index(CODE_RECEPTACLE) + 1], None,
                *CODES_BY_HEIGHT[CODES_BY_HEIGHT.index(CODE_RECEPTACLE) + 1 :]]  # fmt: skip
FAR_LAYER = _LAYER_CODES.index(None)
LAYER_OF_CODE = np.array([_LAYER_CODES.index(code) for code in range(len(CODE_HEIGHT))], np.int8)
LAYER_VALUES = np.array([UNKNOWN if c is None else CODE_VALUE[c] for c in _LAYER_CODES], np.float32)
LAYER_IS_OBSTACLE = np.array([c is not None and bool(CODE_IS_OBSTACLE[c]) for c in _LAYER_CODES])
CODE_HEIGHT_32 = CODE_HEIGHT.astype(np.float32)
AZIMUTH_SAMPLES = 384  # 0.32 degrees: under 7 mm apart at the far plane, less than a map cell
RANGE_STEP_PX = 0.5
FAR_RANGE_STEP_PX = 0.75
NEAR_RANGE = 0.4
SCENE_UPSAMPLE = 8
GRAZING_SPACING = 0.004  # face points at most 4 mm apart
GRAZING_MAX_GAP = 0.1  # farther apart, neighbouring azimuths meet different parts of the scene
FACE_BISECTIONS = 4  # 5 mm range steps -> 0.3 mm
FACE_OFFSET = 0.0006  # rendered face points sit about 0.6 mm in front of the face (measured, frontal view)
MAX_RANGE = 1.18  # just beyond the farthest floor point within the 1 m far plane (1.16 m)
REACH_MARGIN = 0.01  # beyond the nearest-pixel lookups' reach (a scene pixel is 1.3 mm)
GRAZING_FILL = GrazingFill(FACE_OFFSET, GRAZING_SPACING, GRAZING_MAX_GAP)


def polygons_edges(polygons: list[np.ndarray]) -> np.ndarray:
    """(S, 2, 2) edges of closed polygons (each (k, 2)), polygon after polygon, each from its vertex k to k + 1."""
    points = np.concatenate(polygons).astype(np.float64, copy=False)
    sizes = np.array([len(p) for p in polygons])
    following = np.arange(1, len(points) + 1)
    following[np.cumsum(sizes) - 1] = np.cumsum(sizes) - sizes  # each polygon's last vertex closes on its first
    return np.stack([points, points[following]], axis=1)


def exact_faces(segments: np.ndarray, ex: float, ey: float, ux: np.ndarray, uy: np.ndarray, estimate: np.ndarray,
                tolerance: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Refine face distances along rays from (ex, ey) to the nearest outline edge within ``tolerance`` of the
    estimate (the sampled scene is millimetre-coarse; the geometry is exact). Rays with no such edge keep it.
    Returns the distances, the met edges' normals (facing the eye) and their indices (-1: none).
    """
    estimate = np.ascontiguousarray(estimate, dtype=np.float64)
    tolerance = np.ascontiguousarray(np.broadcast_to(np.asarray(tolerance, dtype=np.float64), estimate.shape))
    segments = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    return viewshed.exact_faces(segments, float(ex), float(ey), np.asarray(ux, np.float64),
                                np.asarray(uy, np.float64), estimate, tolerance)  # fmt: skip


@lru_cache(maxsize=64)
def _local_profile(spec: RobotSpec, carrying: bool) -> tuple[np.ndarray, tuple[tuple[int, int, int], ...]]:
    """A robot's camera-visible outline in its own frame: all parts' vertices (P, 2) and (start, stop, code) each."""

    def box(back: float, front: float, half: float) -> list[tuple[float, float]]:
        return [(back, -half), (front, -half), (front, half), (back, half)]

    top_front = BACKPACK_OFFSET + TOP_LENGTH
    parts = [
        (box(top_front, spec.end_effector_location, HALF_WIDTH), CODE_ROBOT_BASE),
        (box(BACKPACK_OFFSET, top_front, HALF_WIDTH), CODE_ROBOT),
        (_BACKPACK_CIRCLE, CODE_ROBOT),
    ]
    if carrying:
        parts.append((box(spec.carry_forward - OBJECT_HALF, spec.carry_forward + OBJECT_HALF, OBJECT_HALF),
                      CODE_CARRIED))  # fmt: skip
    bounds, start = [], 0
    for vertices, code in parts:
        bounds.append((start, start + len(vertices), code))
        start += len(vertices)
    return np.array([v for vertices, _ in parts for v in vertices]), tuple(bounds)


@lru_cache(maxsize=64)
def profile_extent(spec: RobotSpec, carrying: bool) -> float:
    """The farthest a robot's camera-visible outline reaches from its pose (m)."""
    return float(np.hypot(*_local_profile(spec, carrying)[0].T).max())


def robot_profile(robot: SeenRobot, pose: tuple[float, float, float] | None = None) -> list[tuple[np.ndarray, int]]:
    """Another robot as seen by a camera: its low base front, its full-height body and what it carries.

    The hooks body is invisible (it has no visual shape), so cameras do not see it. ``pose``: the robot's pose when
    the caller has just read it.
    """
    x, y, h = robot.pose() if pose is None else pose
    c, s = math.cos(h), math.sin(h)
    local, bounds = _local_profile(robot.spec, bool(robot.carrying))
    world = local @ np.array([[c, s], [-s, c]]) + np.array([x, y])
    return [(world[i:j], code) for i, j, code in bounds]


_BACKPACK_CIRCLE = [(BACKPACK_OFFSET + BACKPACK_RADIUS * math.cos(a), BACKPACK_RADIUS * math.sin(a))
                    for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]  # fmt: skip


class RaycastCamera:
    """Produces captures equivalent to ``RenderedCamera`` from the scene's geometry."""

    def __init__(self, spec: CameraSpec, pixels_per_metre: int):
        self.spec = spec
        self.ppm = pixels_per_metre
        # A grid SCENE_UPSAMPLE times finer than the maps: occluder edges near the camera cast shadows far away,
        # so they need millimetres, not the maps' centimetres (set with the room's size by ``reset``).
        self.scene_grid: MapGrid | None = None

    def reset(self, scene: SceneView) -> None:
        """Rasterise the episode's static layout (floor, obstacles, receptacle) and collect its outline edges."""
        grid, layout = scene.grid, scene.layout
        self.scene_grid = fine = MapGrid(grid.room_length, grid.room_width, grid.pixels_per_metre * SCENE_UPSAMPLE)
        codes = paint_layout(
            np.full(fine.shape, CODE_OBSTACLE, np.uint8),
            fine,
            layout,
            CODE_FLOOR,
            CODE_OBSTACLE,
            CODE_RECEPTACLE,
            include_walls=False,
        )  # outside the room is obstacle already
        self._static_codes = codes
        self._work = codes.copy()  # drawn into per capture and restored box by box
        self._static_edges = polygons_edges(layout.obstacle_polygons(include_walls=True))

    # -- geometry fixed relative to the camera ----------------------------------------------------------------
    @cached_property
    def _polar(self) -> PolarGrid:
        """Sample offsets, elevation tables and frustum limits of the polar grid (computed once)."""
        spec = self.spec
        pitch = math.radians(spec.pitch_deg)
        tan_v = math.tan(math.radians(spec.vertical_fov_deg) / 2)
        tan_h = tan_v * spec.aspect
        # A pixel ray in the heading frame: (cos p - yt sin p, xt, sin p + yt cos p) for tangents (xt, yt).
        yt = np.linspace(-tan_v, tan_v, 2001)
        along = math.cos(pitch) - yt * math.sin(pitch)
        vertical = math.sin(pitch) + yt * math.cos(pitch)
        max_azimuth = math.atan2(tan_h, along.min())
        azimuths = np.linspace(-max_azimuth, max_azimuth, AZIMUTH_SAMPLES)
        # For each azimuth, the rows of the image its vertical plane crosses give its elevation interval.
        low = np.empty(AZIMUTH_SAMPLES)
        high = np.empty(AZIMUTH_SAMPLES)
        for k, a in enumerate(azimuths):
            xt = np.tan(a) * along
            inside = np.abs(xt) <= tan_h * (1 + 1e-9)
            if not inside.any():  # the frustum's very corner: no rows at this azimuth
                low[k] = high[k] = 0.0
                continue
            elevation = np.arctan2(vertical[inside], np.hypot(along[inside], xt[inside]))
            low[k], high[k] = elevation.min(), elevation.max()
        # Fine steps near the camera, where occluder edges decide shadows far away; coarser beyond, where the
        # samples only need to visit every map cell.
        near_step, far_step = RANGE_STEP_PX / self.ppm, FAR_RANGE_STEP_PX / self.ppm
        near = np.arange(1, int(NEAR_RANGE / near_step) + 1) * near_step
        ranges = np.concatenate([near, np.arange(near[-1] + far_step, MAX_RANGE + 1e-9, far_step)])
        steps = np.diff(np.concatenate([[0.0], ranges]))
        relative = CODE_HEIGHT[:, None] - spec.height  # (codes, 1)
        elevation_by_code = np.arctan2(relative, ranges[None]).astype(np.float32)  # (codes, ranges)
        ca, sa = np.cos(azimuths)[:, None], np.sin(azimuths)[:, None]
        # A sample's top is within the far plane (z-depth r cos a cos p + (H - h) sin p <= far) when it is at
        # least this tall (the camera looks down, so taller tops are nearer along its axis).
        min_height = spec.height + (ranges[None] * ca * math.cos(pitch) - spec.far) / -math.sin(pitch)
        far = self._far_points(azimuths, ranges)
        far_ceiling = np.full(AZIMUTH_SAMPLES, -np.inf, np.float32)
        np.maximum.at(far_ceiling, far.azimuth_bin, far.elevation)
        return PolarGrid(
            along=(ranges[None] * ca).astype(np.float32),
            left=(ranges[None] * sa).astype(np.float32),
            elevation_by_code=elevation_by_code,
            low=low.astype(np.float32),
            high=np.minimum(high, 0.0).astype(np.float32),  # the top row is horizontal
            far_ceiling=far_ceiling,
            min_height=min_height.astype(np.float32),
            ranges=ranges,
            steps=steps,
            cos_az=ca[:, 0].astype(np.float32),
            sin_az=sa[:, 0].astype(np.float32),
            far=far,
        )

    def _far_points(self, azimuths: np.ndarray, ranges: np.ndarray) -> FarPoints:
        """Pixel rays that reach the far plane over open floor, as (along, left, z, azimuth bin, range bin, elev)."""
        spec = self.spec
        eye, rays = spec.rays((0.0, 0.0, 0.0))  # heading 0: x = along, y = left
        floor_t = np.where(rays[..., 2] < 0, -eye[2] / np.minimum(rays[..., 2], -1e-9), np.inf)
        far = floor_t > spec.far
        points = eye[:2] + spec.far * rays[far][:, :2] - np.array([spec.forward, 0.0])
        z = eye[2] + spec.far * rays[far][:, 2]
        azimuth = np.arctan2(points[:, 1], points[:, 0])
        horizontal = np.hypot(points[:, 0], points[:, 1])
        k = np.clip(np.rint((azimuth - azimuths[0]) / (azimuths[1] - azimuths[0])).astype(int), 0, len(azimuths) - 1)
        m = np.clip(np.searchsorted(ranges, horizontal) - 1, 0, len(ranges) - 1)
        elevation = np.arctan2(z - spec.height, horizontal)
        return FarPoints(points.astype(np.float32), z, k, m, elevation.astype(np.float32))

    # -- per capture ----------------------------------------------------------------------------------------
    def _dynamic_shapes(self, view: SceneView, viewer: SeenRobot, eye: tuple[float, float], heading: float):
        """Object squares (n, 4, 2) and the other robots' (polygon, code) parts that samples can meet.

        Every sample lies in front of the eye within ``MAX_RANGE``; what lies wholly beyond cannot change a
        capture, so it is neither drawn nor intersected (in large rooms most objects are out of reach).
        """
        ex, ey = eye
        c, s = math.cos(heading), math.sin(heading)
        available = view.objects.available()
        squares = np.zeros((0, 4, 2))
        if len(available):
            poses = view.objects.poses(available)
            dx, dy = poses[:, 0] - ex, poses[:, 1] - ey
            margin = OBJECT_HALF * math.sqrt(2) + REACH_MARGIN
            near = (np.hypot(dx, dy) <= MAX_RANGE + margin) & (dx * c + dy * s >= -margin)
            if near.any():
                squares = object_polygons(poses[near])
        profiles = []
        for r in view.robots:
            if r is viewer:
                continue
            pose = r.pose()
            dx, dy = pose[0] - ex, pose[1] - ey
            margin = profile_extent(r.spec, r.carried_object is not None) + REACH_MARGIN
            if math.hypot(dx, dy) <= MAX_RANGE + margin and dx * c + dy * s >= -margin:  # plain floats: one robot
                profiles += robot_profile(r, pose)
        return squares, profiles

    def _draw_dynamic(self, squares: np.ndarray, profiles) -> tuple[np.ndarray, list, np.ndarray]:
        """Draw the moving things into the reusable scene buffer.

        Returns the buffer, the pixel boxes to restore afterwards and every outline edge of the scene (the layout's,
        then the moving shapes'), all from one compiled pass over the moving shapes' vertices.
        """
        grid = self.scene_grid
        static = self._static_codes
        work = self._work
        shapes = [*squares, *(poly for poly, _ in profiles)]
        if not shapes:
            return work, [], self._static_edges
        codes = [CODE_OBJECT] * len(squares) + [code for _, code in profiles]
        sizes = np.array([len(shape) for shape in shapes])
        rows, cols = static.shape
        points, boxes, edges = viewshed.moving_shapes(np.concatenate(shapes).astype(np.float64, copy=False), sizes,
                                                      float(grid.pixels_per_metre), rows, cols, SHIFT)  # fmt: skip
        stops = np.cumsum(sizes).tolist()
        # One fillPoly per polygon: a single call over several leaves their overlaps unfilled (even-odd rule).
        for start, stop, code in zip([0, *stops[:-1]], stops, codes, strict=True):
            cv2.fillPoly(work, [points[start:stop]], code, cv2.LINE_8, SHIFT)
        return work, boxes.tolist(), np.concatenate([self._static_edges, edges])

    def _restore(self, boxes) -> None:
        static = self._static_codes
        for r0, r1, c0, c1 in boxes:
            self._work[r0:r1, c0:c1] = static[r0:r1, c0:c1]

    def capture(self, view: SceneView, robot: SeenRobot) -> LayeredCapture:
        polar = self._polar
        spec = self.spec
        x, y, h = robot.pose()
        c, s = math.cos(h), math.sin(h)
        ex, ey = x + spec.forward * c, y + spec.forward * s
        scene = self.scene_grid
        squares, profiles = self._dynamic_shapes(view, robot, (ex, ey), h)
        scene_map, boxes, segments = self._draw_dynamic(squares, profiles)
        # Per azimuth, the world direction of its rays (float32 like the sample tables).
        az_x = polar.cos_az * np.float32(c) - polar.sin_az * np.float32(s)
        az_y = polar.cos_az * np.float32(s) + polar.sin_az * np.float32(c)
        eye = Eye(ex, ey, c, s, az_x, az_y)
        # A sample is seen when some ray of the frustum passes above everything nearer and meets it: the rays
        # between the largest elevation of the nearer samples and this sample's own top. A seen sample higher
        # than the one before it is a front face; its rays land on the face, so the sweep bisects the face to a
        # fraction of a millimetre and the point goes just in front of it, where the rendered camera puts it too
        # (a face on a cell border then marks the cell in front, as in the reference).
        raster = SceneRaster(scene_map, scene.pixels_per_metre, CODE_HEIGHT_32, CODE_HEIGHT, CODE_OBSTACLE)
        seen = viewshed.sweep(raster, polar, eye, FACE_BISECTIONS)
        self._restore(boxes)
        rises = seen.rises
        m_rises = seen.range_bin[rises]
        k_rises = seen.azimuth_bin[rises]
        faces = Faces(*exact_faces(segments, ex, ey, az_x[k_rises], az_y[k_rises], seen.face_range[rises],
                                   polar.steps[m_rises]))  # fmt: skip
        # Face points scatter about the face plane, so both the face's cell and the one in front get them.
        points, bounds = viewshed.assemble_points(
            eye, polar, seen, LAYER_OF_CODE[seen.codes], faces, GRAZING_FILL, FAR_LAYER, len(LAYER_VALUES),
        )  # fmt: skip
        return LayeredCapture(points, bounds, LAYER_VALUES, LAYER_IS_OBSTACLE)
