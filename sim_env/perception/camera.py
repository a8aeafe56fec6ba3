"""The forward-facing RGB-D camera of every robot (docs/behaviour.md#camera-and-maps), rendered with PyBullet.

A capture returns what the camera's pixels see as map cells and class values, ready to be written into the
robot's own overhead map. Rendering is the reference path; any faster way to produce the same points must be held
against it in tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise

import numpy as np
import pybullet as p

from sim_env.geometry.cells import CameraRays, frame_cells, points_to_cells
from sim_env.geometry.classes import FLOOR, OBJECT, OBSTACLE, RECEPTACLE, UNKNOWN
from sim_env.perception.scene import SceneView, SeenRobot
from sim_env.robots.spec import BACKPACK_OFFSET, HEIGHT, TOP_LENGTH


@dataclass(frozen=True)
class CameraSpec:
    """Mount and optics of the robot camera (defaults: the reference's)."""

    forward: float = BACKPACK_OFFSET + TOP_LENGTH + 0.002  # 2 mm past a lifted object
    height: float = HEIGHT
    pitch_deg: float = -30.0
    vertical_fov_deg: float = 60.0
    aspect: float = 16 / 9
    near: float = 0.001
    far: float = 1.0
    height_px: int = 156  # int(1.63 * 96)
    width_px: int = 277  # int(16 / 9 * 156)

    @cached_property
    def projection(self) -> tuple[float, ...]:
        return tuple(p.computeProjectionMatrixFOV(self.vertical_fov_deg, self.aspect, self.near, self.far))

    @cached_property
    def tangents(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel tangent-space offsets (right, up) of the rays, each (height_px, width_px).

        TinyRenderer samples pixel (u, v) at its lower-left corner, NDC (2u / W - 1, 1 - 2 (v + 1) / H): with
        that convention the reconstructed floor points lie on the floor to 1e-7 m and wall points on the wall,
        while pixel centres would put them up to 1 cm off at 1 m (measured; the reference's own convention is
        also off-centre).
        """
        t = math.tan(math.radians(self.vertical_fov_deg) / 2)
        u = (2 * np.arange(self.width_px) / self.width_px - 1) * t * self.aspect
        v = (1 - 2 * (np.arange(self.height_px) + 1) / self.height_px) * t
        shape = (self.height_px, self.width_px)
        return np.broadcast_to(u[None], shape), np.broadcast_to(v[:, None], shape)

    @cached_property
    def flat_tangents(self) -> tuple[np.ndarray, np.ndarray]:
        """``tangents`` flattened (row-major, as PyBullet returns images), float32."""
        tu, tv = self.tangents
        return tu.ravel().astype(np.float32), tv.ravel().astype(np.float32)

    def frame(self, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Eye position and the forward, right and up unit vectors of the camera for a robot pose."""
        x, y, h = pose
        c, s = math.cos(h), math.sin(h)
        pitch = math.radians(self.pitch_deg)
        eye = np.array([x + self.forward * c, y + self.forward * s, self.height])
        forward = np.array([c * math.cos(pitch), s * math.cos(pitch), math.sin(pitch)])
        up = np.array([-c * math.sin(pitch), -s * math.sin(pitch), math.cos(pitch)])
        right = np.cross(forward, up)
        return eye, forward, right, up

    def rays(self, pose) -> tuple[np.ndarray, np.ndarray]:
        """Eye and per-pixel ray directions (H, W, 3) scaled so that their component along the axis is 1."""
        eye, forward, right, up = self.frame(pose)
        tu, tv = self.tangents
        return eye, forward + tu[..., None] * right + tv[..., None] * up


@dataclass
class CellCapture:
    """What one rendered capture saw, already reduced to map cells: flat cell indices (N,), their class values (N,)
    and obstacle flags (N,), one entry per cell (the frame's highest point in it, docs/behaviour.md#camera-and-maps)."""

    cells: np.ndarray
    values: np.ndarray
    obstacle: np.ndarray

    def layers(self, grid) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(cells, values, obstacle) to write; the cells are distinct, so the order of writing does not matter."""
        return [(self.cells, self.values, self.obstacle)] if len(self.cells) else []


@dataclass
class LayeredCapture:
    """A capture already split by class, lowest surfaces first: each layer has one value, so overlapping cells
    need no sorting (the highest layer seen in a cell is written last and wins).

    The layers' points are stored back to back so a capture converts to cells with one call.
    """

    points: np.ndarray  # (N, 2) world xy, grouped by layer, lowest layer first
    bounds: np.ndarray  # (L + 1,) where each layer's points start (and the last one ends)
    values: np.ndarray  # (L,) the class value of each layer
    obstacle: np.ndarray  # (L,) whether each layer is obstacle evidence

    def layers(self, grid) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        if not len(self.points):
            return []
        rows, cols = grid.shape
        cells = points_to_cells(self.points, rows, cols, float(grid.pixels_per_metre))
        counts = np.diff(self.bounds)
        values = np.repeat(self.values.astype(np.float32, copy=False), counts)
        obstacle = np.repeat(self.obstacle, counts)
        bounds = self.bounds.tolist()
        return [(cells[a:b], values[a:b], obstacle[a:b]) for a, b in pairwise(bounds) if b > a]


class ClassTable:
    """Maps PyBullet body ids to the overhead-map class values (robots and background are unknown, 0)."""

    def __init__(self, floor: int, obstacles, receptacle: int | None, objects):
        size = max([floor, receptacle or 0, *obstacles, *objects]) + 2
        self.values = np.full(size, UNKNOWN, np.float32)
        self.obstacle = np.zeros(size, bool)
        self.values[floor + 1] = FLOOR
        for b in obstacles:
            self.values[b + 1] = OBSTACLE
            self.obstacle[b + 1] = True
        if receptacle is not None:
            self.values[receptacle + 1] = RECEPTACLE
        for b in objects:
            self.values[b + 1] = OBJECT


class RenderedCamera:
    """Captures with ``pybullet.getCameraImage`` (TinyRenderer, or EGL when its plugin is loaded).

    ``reset(scene)`` at the start of every episode reads which body is which class; ``capture`` then renders.
    """

    def __init__(self, spec: CameraSpec, pixels_per_metre: int):
        self.spec = spec
        self.pixels_per_metre = pixels_per_metre
        self.classes: ClassTable | None = None

    def reset(self, scene: SceneView) -> None:
        world = scene.world
        self.client = world.client
        self.classes = ClassTable(world.floor_id, world.obstacle_ids, world.receptacle_id, scene.objects.ids)

    def capture(self, scene: SceneView, robot: SeenRobot) -> CellCapture:
        spec = self.spec
        eye, forward, right, up = spec.frame(robot.pose())
        view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())
        _, _, _, depth_buffer, segmentation = p.getCameraImage(
            spec.width_px, spec.height_px, view, spec.projection, renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )  # fmt: skip
        buffer = np.ascontiguousarray(depth_buffer, np.float32).ravel()
        seg = np.ascontiguousarray(segmentation, np.int32).ravel()
        tu, tv = spec.flat_tangents
        rays = CameraRays(eye, forward, right, up, tu, tv, spec.near, spec.far)
        # Rays that hit nothing within the far plane are written as unknown at their 1 m point
        # (docs/behaviour.md#camera-and-maps).
        return CellCapture(*frame_cells(buffer, seg, rays, self.classes, scene.grid))
