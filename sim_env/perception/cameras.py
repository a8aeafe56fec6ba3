"""The robot cameras by name (``EnvConfig.camera``): each is built once per env and reset every episode."""

from __future__ import annotations

from typing import Protocol

from sim_env.perception.camera import CameraSpec, CellCapture, LayeredCapture, RenderedCamera
from sim_env.perception.raycast import RaycastCamera
from sim_env.perception.scene import SceneView, SeenRobot
from sim_env.registry import Registry


class Camera(Protocol):
    """A forward-facing RGB-D camera: ``reset`` reads the episode's static scene, ``capture`` one robot's view."""

    spec: CameraSpec

    def reset(self, scene: SceneView) -> None: ...

    def capture(self, scene: SceneView, robot: SeenRobot) -> CellCapture | LayeredCapture: ...


CAMERAS: Registry[type[Camera]] = Registry("camera")
CAMERAS.register("render", RenderedCamera)  # the reference path: PyBullet renders every capture
CAMERAS.register("raycast", RaycastCamera)  # the same captures from the 2.5-D geometry, several times faster
