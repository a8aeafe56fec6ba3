"""The pinhole camera with lens distortion that both the real and the synthetic overhead cameras are.

Room frame: metres, origin at the room's centre, x along its length, y across it, z up (the env's world frame).
A camera's extrinsics are the room-to-camera transform (``rvec``, ``tvec``, OpenCV's convention: a room point X
is at ``R @ X + t`` in the camera frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim_real.errors import RealSetupError


@dataclass(frozen=True)
class Intrinsics:
    """Image size, camera matrix and OpenCV distortion coefficients (k1, k2, p1, p2, k3)."""

    width: int
    height: int
    camera_matrix: np.ndarray = field(repr=False)
    dist_coeffs: np.ndarray = field(repr=False)

    def __post_init__(self):
        k = np.asarray(self.camera_matrix, np.float64)
        d = np.asarray(self.dist_coeffs, np.float64).ravel()
        if k.shape != (3, 3):
            raise RealSetupError(f"camera_matrix must be 3 x 3, got shape {k.shape}")
        if d.size not in (4, 5, 8, 12, 14):
            raise RealSetupError(f"dist_coeffs must have 4, 5, 8, 12 or 14 values (OpenCV), got {d.size}")
        if self.width <= 0 or self.height <= 0:
            raise RealSetupError(f"image size must be positive, got {self.width} x {self.height}")
        object.__setattr__(self, "camera_matrix", k)
        object.__setattr__(self, "dist_coeffs", d)

    @classmethod
    def from_fov(cls, width: int, height: int, horizontal_fov_deg: float, dist=(0.0, 0.0, 0.0, 0.0, 0.0)):
        """A centred camera of square pixels with the given horizontal field of view."""
        f = 0.5 * width / math.tan(math.radians(horizontal_fov_deg) / 2)
        k = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]], np.float64)
        return cls(width, height, k, np.asarray(dist, np.float64))

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "camera_matrix": self.camera_matrix.tolist(),
                "dist_coeffs": self.dist_coeffs.tolist()}  # fmt: skip


@dataclass(frozen=True)
class Extrinsics:
    """Room-to-camera rotation (Rodrigues vector) and translation."""

    rvec: np.ndarray
    tvec: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "rvec", np.asarray(self.rvec, np.float64).reshape(3))
        object.__setattr__(self, "tvec", np.asarray(self.tvec, np.float64).reshape(3))

    @classmethod
    def looking_down(cls, position: tuple[float, float, float], yaw: float = 0.0) -> Extrinsics:
        """A camera at ``position`` (room frame) looking straight down, image x along room x rotated by ``yaw``.

        Image rows then run along -y (a top view drawn the usual way: room +y is up in the image).
        """
        c, s = math.cos(yaw), math.sin(yaw)
        # Camera axes in room coordinates: x_cam = (c, s, 0), y_cam = (s, -c, 0), z_cam = (0, 0, -1).
        rotation = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
        tvec = -rotation @ np.asarray(position, np.float64)
        return cls(cv2.Rodrigues(rotation)[0].ravel(), tvec)

    @property
    def rotation(self) -> np.ndarray:
        return cv2.Rodrigues(self.rvec)[0]

    @property
    def position(self) -> np.ndarray:
        """The camera centre in the room frame."""
        return -self.rotation.T @ self.tvec

    def to_dict(self) -> dict:
        return {"rvec": self.rvec.tolist(), "tvec": self.tvec.tolist()}


@dataclass(frozen=True)
class Camera:
    """One calibrated camera: what it is (intrinsics) and where it is (extrinsics)."""

    name: str
    intrinsics: Intrinsics
    extrinsics: Extrinsics

    def project(self, points: np.ndarray, distort: bool = True) -> np.ndarray:
        """Room points (n, 3) to pixel coordinates (n, 2), through the lens distortion unless ``distort`` is off."""
        pts = np.asarray(points, np.float64).reshape(-1, 1, 3)
        dist = self.intrinsics.dist_coeffs if distort else np.zeros(5)
        image, _ = cv2.projectPoints(pts, self.extrinsics.rvec, self.extrinsics.tvec, self.intrinsics.camera_matrix,
                                     dist)  # fmt: skip
        return image.reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) of the distorted image to room-frame rays: the camera centre and unit directions (n, 3)."""
        k, d = self.intrinsics.camera_matrix, self.intrinsics.dist_coeffs
        normalized = cv2.undistortPoints(np.asarray(pixels, np.float64).reshape(-1, 1, 2), k, d).reshape(-1, 2)
        directions = np.column_stack([normalized, np.ones(len(normalized))]) @ self.extrinsics.rotation
        return self.extrinsics.position, directions / np.linalg.norm(directions, axis=1, keepdims=True)

    def on_plane(self, pixels: np.ndarray, height: float) -> np.ndarray:
        """Where the rays through ``pixels`` meet the horizontal plane z = ``height``: room points (n, 3)."""
        origin, directions = self.rays(pixels)
        dz = directions[:, 2]
        if np.any(np.abs(dz) < 1e-9):
            raise RealSetupError(f"camera {self.name!r} sees the plane z = {height} edge-on")
        scale = (height - origin[2]) / dz
        return origin[None] + scale[:, None] * directions
