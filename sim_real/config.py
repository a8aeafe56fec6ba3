"""The real-robot config file (YAML): cameras, marker ids, robot drivers and the mirror's settings.

    experiment: rescue_1-small_empty-base     # optional: checked against the run's experiment
    markers:
      dictionary: DICT_4X4_50
      robot_side: 0.045                        # metres, the printed black square
      object_side: 0.032
      corner_side: 0.06
      robots: {rescue_0: 0}                    # agent name -> marker id
      objects: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]   # in the env's object order
      corners: [40, 41, 42, 43]                # (-x,-y), (+x,-y), (+x,+y), (-x,+y) corners of the room
    cameras:
      - name: top
        device: 0                              # cv2.VideoCapture's argument
        intrinsics: {width: 1280, height: 800, camera_matrix: [[...]], dist_coeffs: [...]}
        extrinsics: {rvec: [...], tvec: [...]} # or "corners": placed from the corner markers at start
    robots:
      rescue_0: {driver: "mypackage.robots:MyDriver", address: "192.168.1.20"}
    mirror: {control_period: 0.1, object_lost_after: 3.0,
             safety: {max_speed: 0.1, pose_timeout: 0.5}, controller: {lookahead: 0.1}}

Unknown keys are errors; the YAML is read with ``yaml.safe_load``.
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim_real.camera import Camera, Extrinsics, Intrinsics
from sim_real.controller import ControllerSettings
from sim_real.errors import RealSetupError
from sim_real.markers import MarkerLayout
from sim_real.poses import FilterSettings
from sim_real.safety import SafetySettings
from sim_real.setup import MirrorSettings

TOP_KEYS = {"experiment", "markers", "cameras", "robots", "mirror"}
MARKER_KEYS = {"dictionary", "robot_side", "object_side", "corner_side", "robots", "objects", "corners"}
CAMERA_KEYS = {"name", "device", "intrinsics", "extrinsics"}
ROBOT_KEYS = {"driver", "address"}


def _check_keys(section: str, given: dict, valid: set[str]) -> None:
    if not isinstance(given, dict):
        raise RealSetupError(f"{section} must be a mapping, got {type(given).__name__}")
    unknown = sorted(set(given) - valid)
    if unknown:
        raise RealSetupError(f"unknown keys {unknown} in {section}; valid: {sorted(valid)}")


def _settings(cls, section: str, values: dict):
    fields = {f.name for f in dataclasses.fields(cls)}
    _check_keys(section, values, fields)
    return cls(**values)


@dataclass(frozen=True)
class CameraEntry:
    device: int | str
    intrinsics: Intrinsics
    extrinsics: Extrinsics | None  # None: placed from the corner markers when the run starts


@dataclass(frozen=True)
class RealConfig:
    experiment: str | None
    markers: MarkerLayout
    cameras: dict[str, CameraEntry]
    robots: dict[str, dict[str, Any]]
    mirror: MirrorSettings


def load_real_config(path: Path, room: tuple[float, float]) -> RealConfig:
    """Read and check a config file for a room (length, width) in metres."""
    try:
        import yaml
    except ImportError:
        raise RealSetupError("reading a real-robot config needs PyYAML: pip install pyyaml") from None
    path = Path(path)
    if not path.is_file():
        raise RealSetupError(f"no real-robot config at {path}")
    raw = yaml.safe_load(path.read_text()) or {}
    _check_keys(str(path), raw, TOP_KEYS)
    for key in ("markers", "cameras", "robots"):
        if key not in raw:
            raise RealSetupError(f"{path} needs a {key!r} section (see docs/real_robots.md)")
    m = raw["markers"]
    _check_keys("markers", m, MARKER_KEYS)
    sides = {k: float(m[k]) for k in ("robot_side", "object_side", "corner_side") if k in m}
    markers = MarkerLayout.build(m.get("robots", {}), m.get("objects", []), m.get("corners", []), room,
                                 m.get("dictionary", "DICT_4X4_50"), **sides)  # fmt: skip
    cameras = {}
    if not isinstance(raw["cameras"], list) or not raw["cameras"]:
        raise RealSetupError("cameras must be a non-empty list of camera entries")
    for entry in raw["cameras"]:
        _check_keys("a camera entry", entry, CAMERA_KEYS)
        name = str(entry.get("name", f"camera_{len(cameras)}"))
        intr = entry.get("intrinsics")
        if intr is None:
            raise RealSetupError(f"camera {name!r} needs intrinsics (python -m sim_real --calibrate writes them)")
        _check_keys(f"camera {name!r} intrinsics", intr, {"width", "height", "camera_matrix", "dist_coeffs"})
        intrinsics = Intrinsics(int(intr["width"]), int(intr["height"]), np.array(intr["camera_matrix"]),
                                np.array(intr["dist_coeffs"]))  # fmt: skip
        ext = entry.get("extrinsics", "corners")
        extrinsics = None
        if ext != "corners":
            _check_keys(f"camera {name!r} extrinsics", ext, {"rvec", "tvec"})
            extrinsics = Extrinsics(ext["rvec"], ext["tvec"])
        cameras[name] = CameraEntry(entry.get("device", 0), intrinsics, extrinsics)
    robots = raw["robots"]
    _check_keys("robots", robots, set(robots))
    for agent, entry in robots.items():
        _check_keys(f"robot {agent!r}", entry, ROBOT_KEYS)
        if "driver" not in entry:
            raise RealSetupError(f"robot {agent!r} needs a driver ('module:Class')")
    mirror_raw = dict(raw.get("mirror", {}))
    nested = {"safety": SafetySettings, "controller": ControllerSettings, "filter": FilterSettings}
    parts = {k: _settings(cls, f"mirror.{k}", mirror_raw.pop(k, {})) for k, cls in nested.items()}
    mirror = _settings(MirrorSettings, "mirror", {**mirror_raw, **parts})
    return RealConfig(raw.get("experiment"), markers, cameras, robots, mirror)


def make_driver(agent: str, entry: dict[str, Any]):
    """The driver of ``entry['driver']`` (``"module:Class"``), built as ``Class(name=agent, address=...)``."""
    spec = str(entry["driver"])
    module_name, _, attr = spec.partition(":")
    if not attr:
        raise RealSetupError(f"robot {agent!r}: driver {spec!r} must be 'module:Class'")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise RealSetupError(f"robot {agent!r}: cannot load driver {spec!r}: {exc}") from exc
    return factory(name=agent, address=entry.get("address"))


class VideoCaptureFrames:
    """Frames from cameras opened with ``cv2.VideoCapture``, stamped with the clock's time when grabbed."""

    def __init__(self, devices: dict[str, int | str], clock):
        import cv2

        self.clock = clock
        self.captures = {}
        for name, device in devices.items():
            capture = cv2.VideoCapture(device)
            if not capture.isOpened():
                raise RealSetupError(f"camera {name!r}: cannot open video device {device!r}")
            self.captures[name] = capture
        self._last: dict = {}

    def grab(self):
        for name, capture in self.captures.items():
            ok, image = capture.read()
            if ok:
                self._last[name] = (image, self.clock.now())
            # A failed read leaves the old frame, with its old time: the watchdog sees it go stale.
        return dict(self._last)

    def close(self) -> None:
        for capture in self.captures.values():
            capture.release()


def hardware_team(config: RealConfig, agents: list[str]):
    """The ``RealTeam`` of a config: its drivers, its cameras (placed from the corner markers where the config
    gives no extrinsics) and the wall clock."""
    from sim_real.calibration import extrinsics_from_corners
    from sim_real.poses import PoseEstimator
    from sim_real.setup import RealTeam, WallClock

    missing = sorted(set(agents) - set(config.robots))
    if missing:
        raise RealSetupError(f"the config has no robots entry for agents {missing}")
    clock = WallClock()
    frames = VideoCaptureFrames({n: c.device for n, c in config.cameras.items()}, clock)
    first = frames.grab()
    cameras = []
    for name, entry in config.cameras.items():
        if entry.extrinsics is not None:
            cameras.append(Camera(name, entry.intrinsics, entry.extrinsics))
        elif name in first:
            cameras.append(extrinsics_from_corners(first[name][0], entry.intrinsics, config.markers, name)[0])
        else:
            raise RealSetupError(f"camera {name!r} gave no image to place it by the corner markers")
    drivers = {a: make_driver(a, config.robots[a]) for a in agents}
    return RealTeam(config.markers, PoseEstimator(cameras, config.markers), frames, clock, drivers, config.mirror,
                    frames.close)  # fmt: skip
