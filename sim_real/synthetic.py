"""A synthetic overhead camera: renders textured planes (markers, boards) and flat shapes through a real lens.

It stands in for a physical camera in tests and in the loopback setup: an ideal pinhole image is drawn first, then
bent through the lens distortion (every output pixel looks up where its ray lands in the pinhole image), blurred,
and given pixel noise, so the detector and the pose estimator face the same problems as with a real camera.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sim_real.camera import Camera

FLOOR_GRAY = 165
NOISE_BANK = 4
MAP_STEP = 8
WHITE_BORDER = 0.25  # the white quiet zone around a printed marker, in marker sides


@dataclass(frozen=True)
class TexturedPlane:
    """A flat picture in the room: ``texture`` (uint8 gray) with its corners (4, 3) in room metres, in the order
    top-left, top-right, bottom-right, bottom-left of the texture."""

    texture: np.ndarray
    corners: np.ndarray


@dataclass(frozen=True)
class FlatShape:
    """A filled polygon (n, 3) of one gray level (a robot's top, a wall, an object's side)."""

    points: np.ndarray
    gray: int


@dataclass(frozen=True)
class ImagingNoise:
    """What degrades the image: Gaussian blur (pixels, standard deviation) and pixel noise (gray levels)."""

    blur_sigma: float = 0.8
    noise_std: float = 3.0


def marker_plane(texture: np.ndarray, corners: np.ndarray) -> TexturedPlane:
    """A printed marker: its black square's ``corners`` (4, 3) and the white quiet zone added around it."""
    n = texture.shape[0]
    pad = max(1, round(WHITE_BORDER * n))
    padded = cv2.copyMakeBorder(texture, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    centre = corners.mean(axis=0)
    scale = (n + 2 * pad) / n
    return TexturedPlane(padded, centre + (corners - centre) * scale)


class SyntheticCamera:
    """Renders scenes for one ``Camera``; the distortion maps are built once."""

    def __init__(self, camera: Camera, noise: ImagingNoise = ImagingNoise(), seed: int = 0):
        self.camera = camera
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        intr = camera.intrinsics
        w, h = intr.width, intr.height
        # Where each distorted pixel's ray lands in the pinhole image of the same camera matrix: solved on a grid
        # every MAP_STEP pixels and interpolated between (the distortion field is smooth; the full solve costs
        # most of a second per camera).
        xs = np.arange(0, w + MAP_STEP, MAP_STEP, dtype=np.float64)
        ys = np.arange(0, h + MAP_STEP, MAP_STEP, dtype=np.float64)
        grid = np.stack(np.meshgrid(xs, ys), -1)
        normalized = cv2.undistortPoints(
            grid.reshape(-1, 1, 2),
            intr.camera_matrix,
            intr.dist_coeffs,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9),
        )
        k = intr.camera_matrix
        coarse = (normalized.reshape(-1, 2) * (k[0, 0], k[1, 1]) + (k[0, 2], k[1, 2])).reshape(len(ys), len(xs), 2)
        # Bilinear upsampling that keeps the coarse samples at their pixels: remap samples the coarse map itself.
        fx, fy = np.meshgrid(np.arange(w, dtype=np.float32) / MAP_STEP, np.arange(h, dtype=np.float32) / MAP_STEP)
        ideal = cv2.remap(coarse.astype(np.float32), fx, fy, cv2.INTER_LINEAR).reshape(-1, 2)
        lo = np.floor(coarse.reshape(-1, 2).min(axis=0)) - 2  # the coarse samples hold the extremes
        hi = np.ceil(coarse.reshape(-1, 2).max(axis=0)) + 2
        self._offset = -lo  # the pinhole canvas is shifted so that every looked-up pixel lies on it
        self._canvas = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
        mapping = (ideal + self._offset).reshape(h, w, 2).astype(np.float32)
        self._map_x, self._map_y = cv2.convertMaps(mapping[..., 0], mapping[..., 1], cv2.CV_16SC2)
        # Pixel noise drawn once into a bank of frames (drawing a frame's worth costs more than the rest of a
        # render); each render adds one of them, rolled by a random offset.
        self._noise_bank = [np.round(self.rng.standard_normal((h, w), np.float32) * noise.noise_std).astype(np.int16)
                            for _ in range(NOISE_BANK)] if noise.noise_std > 0 else []  # fmt: skip

    def _pinhole(self, points: np.ndarray) -> np.ndarray:
        return self.camera.project(points, distort=False) + self._offset

    def render(self, planes: Sequence[TexturedPlane], shapes: Sequence[FlatShape] = (), floor: int = FLOOR_GRAY
               ) -> np.ndarray:  # fmt: skip
        """The camera's uint8 gray image of ``shapes`` then ``planes`` (later ones drawn over earlier ones)."""
        cw, ch = self._canvas
        canvas = np.full((ch, cw), floor, np.uint8)
        for shape in shapes:
            pts = np.round(self._pinhole(shape.points) * 16).astype(np.int32)
            cv2.fillPoly(canvas, [pts], int(shape.gray), lineType=cv2.LINE_AA, shift=4)
        for plane in planes:
            self._draw_plane(canvas, plane)
        image = cv2.remap(canvas, self._map_x, self._map_y, cv2.INTER_LINEAR)
        if self.noise.blur_sigma > 0:
            image = cv2.GaussianBlur(image, (0, 0), self.noise.blur_sigma)
        if self._noise_bank:
            noise = self._noise_bank[int(self.rng.integers(NOISE_BANK))]
            noise = np.roll(noise, int(self.rng.integers(noise.shape[1])), axis=1)
            image = np.clip(image.astype(np.int16) + noise, 0, 255).astype(np.uint8)
        return image

    def _draw_plane(self, canvas: np.ndarray, plane: TexturedPlane) -> None:
        dst = self._pinhole(plane.corners).astype(np.float32)
        x0, y0 = np.floor(dst.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(dst.max(axis=0)).astype(int) + 1
        ch, cw = canvas.shape
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cw), min(y1, ch)
        if x1 <= x0 or y1 <= y0:
            return  # out of view
        th, tw = plane.texture.shape
        # Pixel centres are integers (OpenCV): a texture's outer edges lie half a pixel outside them.
        src = np.float32([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]])
        homography = cv2.getPerspectiveTransform(src, (dst - (x0, y0)).astype(np.float32))
        size = (x1 - x0, y1 - y0)
        warped = cv2.warpPerspective(plane.texture, homography, size, flags=cv2.INTER_AREA)
        mask = cv2.warpPerspective(np.full_like(plane.texture, 255), homography, size, flags=cv2.INTER_LINEAR)
        roi = canvas[y0:y1, x0:x1]
        alpha = mask.astype(np.float32) / 255.0
        roi[:] = (alpha * warped + (1.0 - alpha) * roi).astype(np.uint8)


class MarkerScene:
    """Textured planes for a setup's markers, the textures made once: ``planes`` places them for given poses."""

    def __init__(self, layout, texture_pixels: int = 120):
        self.layout = layout
        self._textures = {i: layout.marker_image(i, texture_pixels) for i in layout.markers}

    def planes(self, bodies: dict[int, tuple[float, float, float, float]]) -> list[TexturedPlane]:
        """Marker id -> (x, y, yaw, marker plane height) of its body: the printed markers in the room."""
        planes = []
        for marker_id, (x, y, yaw, height) in bodies.items():
            spec = self.layout.markers[marker_id]
            corners = spec.corners_room(x, y, yaw)
            corners[:, 2] = height
            planes.append(marker_plane(self._textures[marker_id], corners))
        return planes

    def corner_bodies(self) -> dict[int, tuple[float, float, float, float]]:
        """The room-corner markers, where the layout puts them on the floor."""
        return {i: (x, y, 0.0, 0.0) for i, (x, y) in self.layout.corner_positions.items()}
