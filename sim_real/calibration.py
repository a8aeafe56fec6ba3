"""Camera calibration: intrinsics from ChArUco board views, extrinsics from the room's corner markers.

OpenCV >= 4.7's path: ``CharucoDetector.detectBoard`` finds the board's chessboard corners, ``matchImagePoints``
pairs them with the board's 3-D points, and ``cv2.calibrateCamera`` solves (the old ``calibrateCameraCharuco`` is
gone). The extrinsics come from ``solvePnP`` on the corner markers' sixteen corners, whose room positions are known.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sim_real.camera import Camera, Extrinsics, Intrinsics
from sim_real.errors import CalibrationError
from sim_real.markers import MarkerLayout, Role
from sim_real.poses import MarkerDetector

MIN_BOARD_CORNERS = 6  # per view: fewer do not constrain a homography with distortion


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares across and down, the square's and the marker's side (metres), the dictionary."""

    squares_x: int = 7
    squares_y: int = 5
    square: float = 0.04
    marker: float = 0.03
    dictionary: str = "DICT_5X5_100"  # another dictionary than the robots' so a board in view never reads as one

    def board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square, self.marker, d)

    def image(self, pixels_per_square: int = 80) -> np.ndarray:
        """The board to print (uint8), with no margin: its outer edges are the board's."""
        size = (self.squares_x * pixels_per_square, self.squares_y * pixels_per_square)
        return self.board().generateImage(size, marginSize=0)


def calibrate_intrinsics(images: Sequence[np.ndarray], spec: BoardSpec = BoardSpec()) -> tuple[Intrinsics, float]:
    """Intrinsics and the RMS reprojection error (pixels) from several views of a ChArUco board."""
    if not images:
        raise CalibrationError("no board images given")
    board = spec.board()
    detector = cv2.aruco.CharucoDetector(board)
    object_points, image_points = [], []
    for image in images:
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        corners, ids, _, _ = detector.detectBoard(gray)
        if ids is None or len(ids) < MIN_BOARD_CORNERS:
            continue
        obj, img = board.matchImagePoints(corners, ids)
        object_points.append(obj)
        image_points.append(img)
    if len(object_points) < 3:
        raise CalibrationError(f"{len(object_points)} of {len(images)} images show at least {MIN_BOARD_CORNERS} "
                               f"board corners; calibration needs 3 or more such views")  # fmt: skip
    h, w = images[0].shape[:2]
    rms, k, d, _, _ = cv2.calibrateCamera(object_points, image_points, (w, h), None, None)
    return Intrinsics(w, h, k, d.ravel()[:5]), float(rms)


def extrinsics_from_corners(image: np.ndarray, intrinsics: Intrinsics, layout: MarkerLayout, name: str = "camera"
                            ) -> tuple[Camera, float]:  # fmt: skip
    """The camera placed in the room from the corner markers it sees, with the RMS reprojection error (pixels)."""
    detected = MarkerDetector(layout).detect(image)
    room, pixels = [], []
    for spec in layout.of_role(Role.CORNER):
        if spec.marker_id in detected:
            x, y = layout.corner_positions[spec.marker_id]
            room.append(spec.corners_room(x, y, 0.0))
            pixels.append(detected[spec.marker_id])
    if len(room) < 2:
        ids = [s.marker_id for s in layout.of_role(Role.CORNER)]
        raise CalibrationError(f"the image shows {len(room)} of the 4 corner markers ({ids}); 2 or more are needed")
    obj, img = np.concatenate(room), np.concatenate(pixels).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, intrinsics.camera_matrix, intrinsics.dist_coeffs,
                                  flags=cv2.SOLVEPNP_ITERATIVE)  # fmt: skip
    if not ok:
        raise CalibrationError("solvePnP found no camera pose for the corner markers")
    camera = Camera(name, intrinsics, Extrinsics(rvec, tvec))
    error = float(np.sqrt(np.mean(np.sum((camera.project(obj) - img) ** 2, axis=1))))
    return camera, error
