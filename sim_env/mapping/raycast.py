"""A fast camera for the 2.5-D scene: visibility by a viewshed sweep instead of rendering (``camera="raycast"``).

Everything in the rooms stands on a flat floor as a vertical extrusion (walls and dividers 0.1 m, objects 0.044 m,
robots 0.07 m), so what a camera pixel sees is decided in the vertical plane of its azimuth. The scene is sampled on
a polar grid around the camera (azimuth x range, fixed relative to the robot, so all geometry is precomputed);
along each azimuth a sample is seen when some ray of the camera's frustum passes above everything nearer and meets
it: the rays between the largest elevation angle of the nearer samples and this sample's own top. The seen samples
become the points of a :class:`~sim_env.mapping.camera.Capture`, with the rendered camera's classes; a test holds
the resulting maps against the rendered path on every layout.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np

from sim_env.layouts.base import RECEPTACLE_SIZE, WALL_HEIGHT
from sim_env.mapping.camera import UNKNOWN, CameraSpec, Capture
from sim_env.mapping.grid import MapGrid
from sim_env.mapping.observation import FLOOR, OBJECT, OBSTACLE, RECEPTACLE
from sim_env.mapping.raster import fill_convex, fill_polygons, object_polygons, robot_footprint, to_cv_fill_points
from sim_env.robots.spec import (
    BACKPACK_OFFSET,
    BASE_HEIGHT,
    CARRY_HEIGHT,
    HALF_WIDTH,
    HEIGHT,
    OBJECT_HALF,
    OBJECT_SIZE,
    TOP_LENGTH,
)

if TYPE_CHECKING:
    from sim_env.core import Simulation
    from sim_env.robots.robot import Robot

# Scene codes, in the order a frame writes them (the reference keeps each cell's highest point of a frame).
CODE_FLOOR, CODE_RECEPTACLE, CODE_ROBOT_BASE, CODE_OBJECT, CODE_ROBOT, CODE_CARRIED, CODE_OBSTACLE = range(7)
# Robots are as tall as the camera; a hair more makes the horizontal top rows hit them, as they do when rendered.
# The front of a robot's base is lower than its body; a carried object rides above the camera's height.
CODE_HEIGHT = np.array([0.0, 0.0, BASE_HEIGHT, OBJECT_SIZE, HEIGHT + 1e-4, CARRY_HEIGHT + OBJECT_HALF, WALL_HEIGHT])
CODE_VALUE = np.array([FLOOR, RECEPTACLE, UNKNOWN, OBJECT, UNKNOWN, OBJECT, OBSTACLE], np.float32)
CODE_IS_OBSTACLE = np.array([False, False, False, False, False, False, True])
AZIMUTH_SAMPLES = 512
RANGE_STEP_PX = 0.5
SCENE_UPSAMPLE = 4
FACE_BISECTIONS = 4  # 5 mm range steps -> 0.3 mm
FACE_OFFSET = 0.0006  # rendered face points sit about 0.6 mm in front of the face (measured)
MAX_RANGE = 1.25  # beyond the farthest point a 1 m z-depth reaches (about 1.16 m)


def polygon_edges(polygon: np.ndarray) -> np.ndarray:
    """(k, 2, 2) edges of a closed polygon (k, 2)."""
    polygon = np.asarray(polygon, dtype=np.float64)
    return np.stack([polygon, np.roll(polygon, -1, axis=0)], axis=1)


def exact_faces(segments: np.ndarray, ex: float, ey: float, ux: np.ndarray, uy: np.ndarray, estimate: np.ndarray,
                tolerance: float) -> np.ndarray:  # fmt: skip
    """Refine face distances along rays from (ex, ey) to the nearest outline edge within ``tolerance`` of the
    estimate (the sampled scene is millimetre-coarse; the geometry is exact). Rays with no such edge keep it."""
    a, b = segments[:, 0], segments[:, 1]
    d = b - a  # (S, 2)
    rel = a - np.array([ex, ey])  # (S, 2)
    denom = ux[:, None] * d[None, :, 1] - uy[:, None] * d[None, :, 0]  # (n, S) cross(u, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rel[None, :, 0] * d[None, :, 1] - rel[None, :, 1] * d[None, :, 0]) / denom
        s = (rel[None, :, 0] * uy[:, None] - rel[None, :, 1] * ux[:, None]) / denom
    valid = (np.abs(denom) > 1e-12) & (s >= 0) & (s <= 1) & (np.abs(t - estimate[:, None]) <= tolerance)
    t = np.where(valid, t, np.inf)
    best = t.min(axis=1)
    return np.where(np.isfinite(best), best, estimate)


def robot_profile(robot: Robot) -> list[tuple[np.ndarray, int]]:
    """Another robot as seen by a camera: its low base front, its full-height body and what it carries.

    The hooks body is invisible (it has no visual shape), so cameras do not see it.
    """
    x, y, h = robot.pose()
    c, s = math.cos(h), math.sin(h)
    spec = robot.spec

    def box(back: float, front: float, half: float) -> np.ndarray:
        local = np.array([(back, -half), (front, -half), (front, half), (back, half)])
        return np.stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c], axis=1)

    top_front = BACKPACK_OFFSET + TOP_LENGTH
    parts = [(box(top_front, spec.end_effector_location, HALF_WIDTH), CODE_ROBOT_BASE)]
    footprint = robot_footprint(spec, (x, y, h), False)
    parts.append((box(BACKPACK_OFFSET, top_front, HALF_WIDTH), CODE_ROBOT))
    parts.append((footprint.polygons()[-1], CODE_ROBOT))  # the backpack
    if robot.carrying:
        parts.append((box(spec.carry_forward - OBJECT_HALF, spec.carry_forward + OBJECT_HALF, OBJECT_HALF),
                      CODE_CARRIED))  # fmt: skip
    return parts


class RaycastCamera:
    """Produces captures equivalent to :class:`~sim_env.mapping.camera.RenderedCamera` from the scene's geometry."""

    def __init__(self, spec: CameraSpec, pixels_per_metre: int):
        self.spec = spec
        self.ppm = pixels_per_metre

    # -- geometry fixed relative to the camera ----------------------------------------------------------------
    @cached_property
    def _polar(self):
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
        ranges = np.arange(1, int(MAX_RANGE * self.ppm / RANGE_STEP_PX) + 1) * (RANGE_STEP_PX / self.ppm)
        relative = CODE_HEIGHT[:, None] - spec.height  # (codes, 1)
        elevation_by_code = np.arctan2(relative, ranges[None]).astype(np.float32)  # (codes, ranges)
        ca, sa = np.cos(azimuths)[:, None], np.sin(azimuths)[:, None]
        # z-depth of each sample's top along the camera axis, per code: (codes, azimuths, ranges)
        depth = (ranges[None, None] * ca[None] * math.cos(pitch) + relative[:, :, None] * math.sin(pitch))
        return {
            "along": (ranges[None] * ca).astype(np.float32),  # (A, M) offsets from the eye's ground point
            "left": (ranges[None] * sa).astype(np.float32),
            "low": low[:, None].astype(np.float32),
            "high": np.minimum(high, 0.0)[:, None].astype(np.float32),  # the top row is horizontal
            "elevation": elevation_by_code,
            "depth_ok": depth <= spec.far,
            "range_index": np.arange(len(ranges)),
            "ranges": ranges,
            "step": RANGE_STEP_PX / self.ppm,
            "far": self._far_points(azimuths, ranges),
        }

    def _far_points(self, azimuths: np.ndarray, ranges: np.ndarray):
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
        return points.astype(np.float32), z, k, m, elevation.astype(np.float32)

    def _segments(self, sim: Simulation, viewer: Robot) -> np.ndarray:
        """Every outline edge of the scene as (S, 2, 2) world segments: obstacles, objects, other robots."""
        key = id(sim.layout)
        if getattr(self, "_static_segments", (None,))[0] != key:
            polys = sim.layout.obstacle_polygons(include_walls=True)
            self._static_segments = (key, np.concatenate([polygon_edges(p) for p in polys]))
        parts = [self._static_segments[1]]
        available = sim.objects.available()
        if len(available):
            parts += [polygon_edges(p) for p in object_polygons(sim.objects.poses(available))]
        for r in sim.robots:
            if r is not viewer:
                parts += [polygon_edges(p) for p, _ in robot_profile(r)]
        return np.concatenate(parts)

    @staticmethod
    def _face_distance(scene_map, scene: MapGrid, ex, ey, ux, uy, near, far, height) -> np.ndarray:
        """Bisect where each ray (from the eye along (ux, uy)) first meets a cell at least ``height`` tall."""
        rows, cols = scene.shape
        ppm = scene.pixels_per_metre
        for _ in range(FACE_BISECTIONS):
            mid = (near + far) / 2
            mx = (cols / 2 + (ex + ux * mid) * ppm - 0.5).astype(np.float32)[None]
            my = (rows / 2 - (ey + uy * mid) * ppm - 0.5).astype(np.float32)[None]
            code = cv2.remap(scene_map, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=CODE_OBSTACLE)[0]  # fmt: skip
            inside = CODE_HEIGHT[code] >= height
            far = np.where(inside, mid, far)
            near = np.where(inside, near, mid)
        return far

    # -- per capture ----------------------------------------------------------------------------------------
    def scene_codes(self, sim: Simulation, viewer: Robot) -> np.ndarray:
        """The scene as codes on the map grid: the static room, then objects and the other robots."""
        grid = self.scene_grid(sim)
        codes = self._static_codes(sim).copy()
        available = sim.objects.available()
        if len(available):
            fill_convex(codes, grid, object_polygons(sim.objects.poses(available)), CODE_OBJECT)
        for r in sim.robots:
            if r is not viewer:
                for poly, code in robot_profile(r):
                    cv2.fillPoly(codes, [to_cv_fill_points(grid, poly)], code, cv2.LINE_8, 4)
        return codes

    def scene_grid(self, sim: Simulation) -> MapGrid:
        """A grid SCENE_UPSAMPLE times finer than the maps: occluder edges near the camera cast shadows far away,
        so they need millimetres, not the maps' centimetres."""
        grid = sim.grid
        return MapGrid(grid.room_length, grid.room_width, grid.pixels_per_metre * SCENE_UPSAMPLE)

    def _static_codes(self, sim: Simulation) -> np.ndarray:
        key = id(sim.layout)
        cached = getattr(self, "_static", None)
        if cached is None or cached[0] != key:
            grid = self.scene_grid(sim)
            codes = np.full(grid.shape, CODE_OBSTACLE, np.uint8)
            room = sim.layout.room
            rect = np.array([(room.xmin, room.ymin), (room.xmax, room.ymin), (room.xmax, room.ymax),
                             (room.xmin, room.ymax)])  # fmt: skip
            fill_polygons(codes, grid, [rect], CODE_FLOOR)
            fill_polygons(codes, grid, sim.layout.obstacle_polygons(include_walls=False), CODE_OBSTACLE)
            if sim.layout.receptacle is not None:
                rx, ry = sim.layout.receptacle
                h = RECEPTACLE_SIZE / 2
                square = np.array([(rx - h, ry - h), (rx + h, ry - h), (rx + h, ry + h), (rx - h, ry + h)])
                fill_polygons(codes, grid, [square], CODE_RECEPTACLE)
            self._static = cached = (key, codes)
        return cached[1]

    def capture(self, sim: Simulation, robot: Robot) -> Capture:
        polar = self._polar
        spec = self.spec
        x, y, h = robot.pose()
        c, s = math.cos(h), math.sin(h)
        ex, ey = x + spec.forward * c, y + spec.forward * s
        scene = self.scene_grid(sim)
        rows, cols = scene.shape
        ppm = scene.pixels_per_metre
        # World positions of the samples, then their map pixels (OpenCV coordinates: pixel centres at integers).
        wx = ex + polar["along"] * c - polar["left"] * s
        wy = ey + polar["along"] * s + polar["left"] * c
        map_x = (cols / 2 + wx * ppm - 0.5).astype(np.float32)
        map_y = (rows / 2 - wy * ppm - 0.5).astype(np.float32)
        scene_map = self.scene_codes(sim, robot)
        codes = cv2.remap(scene_map, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=CODE_OBSTACLE)  # fmt: skip
        elevation = polar["elevation"][codes, polar["range_index"]]
        reach = np.maximum.accumulate(elevation, axis=1)
        before = np.empty_like(reach)
        before[:, 0] = -np.pi / 2
        before[:, 1:] = reach[:, :-1]
        k_index = np.arange(codes.shape[0])[:, None]
        # A sample is seen when some ray of the frustum passes above everything nearer and meets it: the rays
        # between the largest elevation of the nearer samples and this sample's own top.
        seen = np.minimum(elevation, polar["high"]) > np.maximum(before, polar["low"])
        seen &= polar["depth_ok"][codes, k_index, polar["range_index"]]
        seen_codes = codes[seen]
        heights = CODE_HEIGHT[seen_codes]
        # A sample higher than the one before it is a front face. Its rays land on the face, so find the face
        # to a fraction of a millimetre and put the point just in front of it, where the rendered camera puts
        # it too (a face on a cell border then marks the cell in front, as in the reference).
        rises = np.zeros_like(seen)
        rises[:, 1:] = CODE_HEIGHT[codes[:, 1:]] > CODE_HEIGHT[codes[:, :-1]]
        rises = rises[seen]
        ranges = np.broadcast_to(polar["ranges"], codes.shape)[seen]
        unit_x, unit_y = (wx[seen] - ex) / ranges, (wy[seen] - ey) / ranges
        face = self._face_distance(scene_map, scene, ex, ey, unit_x[rises], unit_y[rises],
                                   ranges[rises] - polar["step"], ranges[rises], heights[rises])
        face = exact_faces(self._segments(sim, robot), ex, ey, unit_x[rises], unit_y[rises], face,
                           polar["step"]) - FACE_OFFSET  # fmt: skip
        # Face points scatter about the face plane, so both the face's cell and the one in front get them.
        distance = np.concatenate([ranges, face])
        ux, uy = np.concatenate([unit_x, unit_x[rises]]), np.concatenate([unit_y, unit_y[rises]])
        points = np.stack([ex + ux * distance, ey + uy * distance, np.concatenate([heights, heights[rises]])], axis=1)
        seen_codes = np.concatenate([seen_codes, seen_codes[rises]])
        values = CODE_VALUE[seen_codes]
        obstacle = CODE_IS_OBSTACLE[seen_codes]
        # Rays that pass everything within the far plane are written as unknown at their 1 m point.
        fpts, fz, fk, fm, felev = polar["far"]
        open_far = felev > reach[fk, fm]
        if open_far.any():
            fx = fpts[open_far, 0] * c - fpts[open_far, 1] * s
            fy = fpts[open_far, 0] * s + fpts[open_far, 1] * c
            points = np.vstack([points, np.stack([ex + fx, ey + fy, fz[open_far]], axis=1)])
            values = np.concatenate([values, np.full(int(open_far.sum()), UNKNOWN, np.float32)])
            obstacle = np.concatenate([obstacle, np.zeros(int(open_far.sum()), bool)])
        return Capture(points, values, obstacle)
