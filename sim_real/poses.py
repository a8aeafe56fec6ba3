"""From camera images to room poses: marker detection, one pose per marker, several cameras fused, and filtering.

Each marker lies on a horizontal plane of known height (a robot's top, an object's top, the floor), so its pose
comes from where the rays through its four detected corners meet that plane: no depth to guess, which is what
makes one overhead camera accurate to millimetres. A marker seen by several cameras gets the mean of their poses.
``PoseFilter`` then rejects jumps no robot could make and smooths what is left, and remembers when it last saw
each marker, so the mirror knows what is stale or gone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim_real.camera import Camera
from sim_real.errors import RealSetupError
from sim_real.markers import MarkerLayout, Role


@dataclass(frozen=True)
class Pose:
    """A body's pose on the floor plane: x, y (room metres) and yaw (radians), with the time it was seen."""

    x: float
    y: float
    yaw: float
    time: float = 0.0

    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


class MarkerDetector:
    """ArUco detection (OpenCV >= 4.7's ``ArucoDetector``) with sub-pixel corner refinement."""

    def __init__(self, layout: MarkerLayout):
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        self._detector = cv2.aruco.ArucoDetector(layout.aruco_dictionary, params)
        self._known = set(layout.markers)

    def detect(self, image: np.ndarray) -> dict[int, np.ndarray]:
        """Marker id -> its four corners (4, 2) in pixels, for the ids of the layout (others are ignored)."""
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(image)
        if ids is None:
            return {}
        return {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True) if int(i) in self._known}


def marker_pose(camera: Camera, corners: np.ndarray, height: float, offset: float) -> tuple[float, float, float]:
    """A body's (x, y, yaw) from its marker's four pixel corners (ArUco order) on the plane z = ``height``."""
    room = camera.on_plane(corners, height)[:, :2]
    centre = room.mean(axis=0)
    # The marker's x axis: from the left edge's midpoint to the right edge's (corners TL, TR, BR, BL).
    axis = (room[1] + room[2]) / 2 - (room[0] + room[3]) / 2
    yaw = math.atan2(axis[1], axis[0])
    return float(centre[0] - offset * math.cos(yaw)), float(centre[1] - offset * math.sin(yaw)), yaw


def circular_mean(angles) -> float:
    return float(math.atan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))


class PoseEstimator:
    """Every camera's detections to one pose per marker id (robots, objects, corners)."""

    def __init__(self, cameras: list[Camera], layout: MarkerLayout):
        if not cameras:
            raise RealSetupError("give at least one camera")
        self.cameras = {c.name: c for c in cameras}
        self.layout = layout
        self.detector = MarkerDetector(layout)

    def estimate(self, images: Mapping[str, np.ndarray], time: float) -> dict[int, Pose]:
        """Marker id -> pose at ``time`` from one image per camera (by camera name)."""
        unknown = sorted(set(images) - set(self.cameras))
        if unknown:
            raise RealSetupError(f"images for unknown cameras {unknown}; cameras: {sorted(self.cameras)}")
        seen: dict[int, list[tuple[float, float, float]]] = {}
        for name, image in images.items():
            camera = self.cameras[name]
            for marker_id, corners in self.detector.detect(image).items():
                spec = self.layout.markers[marker_id]
                seen.setdefault(marker_id, []).append(marker_pose(camera, corners, spec.height, spec.offset))
        return {i: Pose(float(np.mean([p[0] for p in ps])), float(np.mean([p[1] for p in ps])),
                        circular_mean([p[2] for p in ps]), time) for i, ps in seen.items()}  # fmt: skip


@dataclass(frozen=True)
class FilterSettings:
    """How poses are filtered per marker."""

    smoothing: float = 0.5
    """Weight of a new observation in the exponential average (1: no smoothing)."""
    max_speed: float = 0.6
    """Metres per second no body exceeds: a detection implying more is an outlier (a misread id) and dropped..."""
    max_rejections: int = 3
    """...unless it repeats this many times in a row: then the body did move (it was carried, or put back)."""

    def __post_init__(self):
        if not 0 < self.smoothing <= 1:
            raise RealSetupError(f"smoothing must be in (0, 1], got {self.smoothing!r}")
        if not self.max_speed > 0:
            raise RealSetupError(f"max_speed must be positive, got {self.max_speed!r}")
        if self.max_rejections < 0:
            raise RealSetupError(f"max_rejections must be >= 0, got {self.max_rejections!r}")


@dataclass
class _Track:
    pose: Pose
    rejected: int = 0


@dataclass
class PoseFilter:
    """The filtered latest pose of every marker, and when each was last seen."""

    settings: FilterSettings = field(default_factory=FilterSettings)
    tracks: dict[int, _Track] = field(default_factory=dict)

    def update(self, observed: Mapping[int, Pose]) -> None:
        s = self.settings
        for marker_id, pose in observed.items():
            track = self.tracks.get(marker_id)
            if track is None:
                self.tracks[marker_id] = _Track(pose)
                continue
            dt = max(pose.time - track.pose.time, 1e-3)
            jump = math.hypot(pose.x - track.pose.x, pose.y - track.pose.y)
            if jump > s.max_speed * dt + 0.01 and track.rejected < s.max_rejections:
                track.rejected += 1
                continue
            if track.rejected >= s.max_rejections:
                track.pose, track.rejected = pose, 0  # a real move: start over from here
                continue
            a = s.smoothing
            dyaw = math.atan2(math.sin(pose.yaw - track.pose.yaw), math.cos(pose.yaw - track.pose.yaw))
            track.pose = Pose(track.pose.x + a * (pose.x - track.pose.x), track.pose.y + a * (pose.y - track.pose.y),
                              track.pose.yaw + a * dyaw, pose.time)  # fmt: skip
            track.rejected = 0

    def latest(self, marker_id: int) -> Pose | None:
        track = self.tracks.get(marker_id)
        return None if track is None else track.pose

    def age(self, marker_id: int, now: float) -> float:
        """Seconds since ``marker_id`` was last accepted (inf when never seen)."""
        track = self.tracks.get(marker_id)
        return math.inf if track is None else now - track.pose.time


def robots_and_objects(layout: MarkerLayout, poses: Mapping[int, Pose]) -> tuple[dict[str, Pose], dict[int, Pose]]:
    """Split marker poses into robots (by agent name) and objects (by env object index)."""
    robots, objects = {}, {}
    for marker_id, pose in poses.items():
        spec = layout.markers[marker_id]
        if spec.role is Role.ROBOT:
            robots[spec.name] = pose
        elif spec.role is Role.OBJECT:
            objects[int(spec.name.split("_")[1])] = pose
    return robots, objects
