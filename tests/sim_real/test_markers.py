"""Poses from fiducial markers: accuracy on synthetic images through a distorted, blurred, noisy lens; the ChArUco
calibration and the corner-marker extrinsics recovering a known camera; the printable sheet; the pose filter."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from sim_real.calibration import BoardSpec, calibrate_intrinsics, extrinsics_from_corners
from sim_real.camera import Camera, Extrinsics, Intrinsics
from sim_real.errors import CalibrationError, RealSetupError
from sim_real.markers import MarkerLayout, Role
from sim_real.poses import MarkerDetector, Pose, PoseEstimator, PoseFilter
from sim_real.sheet import write_sheet
from sim_real.synthetic import ImagingNoise, MarkerScene, SyntheticCamera, TexturedPlane

# Bounds on the pose error (measured: under 1 mm and 0.3 degrees for robots, 2.2 degrees for the smaller object
# markers, over these scenes); a bound several times the measurement, so a wrong axis or offset fails by far.
MAX_POSITION_ERROR_MM = 3.0
MAX_ROBOT_YAW_ERROR_DEG = 1.5
MAX_OBJECT_YAW_ERROR_DEG = 5.0


def _random_scene(layout: MarkerLayout, rng: np.random.Generator):
    """Random poses, one body per cell of a 10 cm grid over the room (jittered), so no two bodies overlap."""
    truth, bodies = {}, {}
    cells = [(x, y) for x in np.arange(-0.45, 0.46, 0.1) for y in np.arange(-0.2, 0.21, 0.1)]
    order = rng.permutation(len(cells))
    for spec, cell in zip((s for s in layout.markers.values() if s.role is not Role.CORNER), order, strict=False):
        x, y = np.asarray(cells[cell]) + rng.uniform(-0.015, 0.015, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        truth[spec.marker_id] = (x, y, yaw)
        bodies[spec.marker_id] = (x, y, yaw, spec.height)
    return truth, bodies


def _errors(truth, poses):
    out = {}
    for i, (x, y, yaw) in truth.items():
        p = poses[i]
        out[i] = (1000 * math.hypot(p.x - x, p.y - y), abs(math.degrees(math.remainder(p.yaw - yaw, 2 * math.pi))))
    return out


def test_poses_from_synthetic_images_are_accurate_to_millimetres(layout, camera):
    synth = SyntheticCamera(camera, ImagingNoise(blur_sigma=0.8, noise_std=3.0), seed=1)
    scene = MarkerScene(layout)
    estimator = PoseEstimator([camera], layout)
    rng = np.random.default_rng(0)
    position, robot_yaw, object_yaw = [], [], []
    for _ in range(3):
        truth, bodies = _random_scene(layout, rng)
        poses = estimator.estimate({"top": synth.render(scene.planes(bodies))}, time=0.0)
        assert set(truth) <= set(poses), f"markers not found: {sorted(set(truth) - set(poses))}"
        for i, (mm, deg) in _errors(truth, poses).items():
            position.append(mm)
            (robot_yaw if layout.markers[i].role is Role.ROBOT else object_yaw).append(deg)
    print(f"pose error: position max {max(position):.2f} mm mean {np.mean(position):.2f} mm; yaw max robots "
          f"{max(robot_yaw):.2f} deg, objects {max(object_yaw):.2f} deg")  # fmt: skip
    assert max(position) < MAX_POSITION_ERROR_MM
    assert max(robot_yaw) < MAX_ROBOT_YAW_ERROR_DEG
    assert max(object_yaw) < MAX_OBJECT_YAW_ERROR_DEG


def test_ignoring_the_lens_distortion_would_be_centimetres_off(layout, camera):
    """The error bound above means something: the same images read with a distortion-free model are far off."""
    synth = SyntheticCamera(camera, ImagingNoise(0.8, 3.0), seed=1)
    truth, bodies = _random_scene(layout, np.random.default_rng(0))
    image = synth.render(MarkerScene(layout).planes(bodies))
    plain = Camera("top", Intrinsics(1280, 800, camera.intrinsics.camera_matrix, np.zeros(5)), camera.extrinsics)
    poses = PoseEstimator([plain], layout).estimate({"top": image}, 0.0)
    assert max(mm for mm, _ in _errors(truth, poses).values()) > 5 * MAX_POSITION_ERROR_MM


def test_two_cameras_fuse_into_one_pose(layout, camera):
    left = Camera("left", camera.intrinsics, Extrinsics.looking_down((-0.25, 0.0, 1.0)))
    right = Camera("right", camera.intrinsics, Extrinsics.looking_down((0.25, 0.0, 1.0)))
    scene = MarkerScene(layout)
    truth, bodies = _random_scene(layout, np.random.default_rng(3))
    images = {c.name: SyntheticCamera(c, ImagingNoise(0.8, 3.0), seed=k).render(scene.planes(bodies))
              for k, c in enumerate((left, right))}  # fmt: skip
    poses = PoseEstimator([left, right], layout).estimate(images, 0.0)
    assert max(mm for mm, _ in _errors(truth, poses).values()) < MAX_POSITION_ERROR_MM
    with pytest.raises(RealSetupError, match="unknown cameras"):
        PoseEstimator([left], layout).estimate(images, 0.0)


def _board_views(camera: Camera, spec: BoardSpec, n: int) -> list[np.ndarray]:
    """The board held at ``n`` poses under the camera, tilted up to 35 degrees, spread over the image."""
    rng = np.random.default_rng(5)
    texture = spec.image(60)
    w, h = spec.squares_x * spec.square, spec.squares_y * spec.square
    local = np.array([[-w / 2, h / 2, 0], [w / 2, h / 2, 0], [w / 2, -h / 2, 0], [-w / 2, -h / 2, 0]])
    synth = SyntheticCamera(camera, ImagingNoise(0.7, 2.0), seed=2)
    views = []
    for _ in range(n):
        rotation = cv2.Rodrigues(rng.uniform(-0.6, 0.6, 3) * (1, 1, 3))[0]
        centre = (rng.uniform(-0.45, 0.45), rng.uniform(-0.25, 0.25), rng.uniform(0.0, 0.45))
        views.append(synth.render([TexturedPlane(texture, local @ rotation.T + centre)]))
    return views


def test_charuco_calibration_recovers_the_lens(layout, camera):
    spec = BoardSpec()
    intrinsics, rms = calibrate_intrinsics(_board_views(camera, spec, 14), spec)
    truth = camera.intrinsics
    assert rms < 1.0
    assert intrinsics.camera_matrix[0, 0] == pytest.approx(truth.camera_matrix[0, 0], rel=0.02)
    assert intrinsics.camera_matrix[:2, 2] == pytest.approx(truth.camera_matrix[:2, 2], abs=12)
    # What matters downstream: the calibrated camera, placed in the room by the corner markers as on hardware,
    # reads room points (over the whole small room) seen through the true lens back where they are.
    scene = MarkerScene(layout)
    corners = SyntheticCamera(camera, ImagingNoise(0.8, 3.0)).render(scene.planes(scene.corner_bodies()))
    calibrated, _ = extrinsics_from_corners(corners, intrinsics, layout, "top")
    room = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 9), np.linspace(-0.25, 0.25, 5), [0.0]), -1).reshape(-1, 3)
    assert np.abs(calibrated.on_plane(camera.project(room), 0.0) - room).max() < 0.003


def test_calibration_without_board_views_says_so(camera):
    blank = np.full((800, 1280), 160, np.uint8)
    with pytest.raises(CalibrationError, match="0 of 3 images"):
        calibrate_intrinsics([blank] * 3)


def test_corner_markers_place_the_camera_in_the_room(layout, camera):
    scene = MarkerScene(layout)
    image = SyntheticCamera(camera, ImagingNoise(0.8, 3.0)).render(scene.planes(scene.corner_bodies()))
    placed, rms = extrinsics_from_corners(image, camera.intrinsics, layout, "top")
    assert rms < 0.5
    assert np.linalg.norm(placed.extrinsics.position - camera.extrinsics.position) < 0.01
    with pytest.raises(CalibrationError, match="0 of the 4 corner markers"):
        extrinsics_from_corners(np.full((800, 1280), 160, np.uint8), camera.intrinsics, layout)


def test_the_marker_sheet_prints_every_marker_at_true_size(layout, tmp_path):
    dpi = 150
    pngs = write_sheet(layout, tmp_path / "markers.png", dpi=dpi)  # A4 pages at true size: several
    assert pngs[0].name == "markers.png" and all(p.is_file() for p in pngs)
    found = {}
    for png in pngs:
        found.update(MarkerDetector(layout).detect(cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)))
    assert set(found) == set(layout.markers)
    for i, corners in found.items():
        side_px = np.linalg.norm(corners[1] - corners[0])
        assert side_px == pytest.approx(layout.markers[i].side * dpi / 0.0254, abs=2.5)
    pytest.importorskip("matplotlib")
    (pdf,) = write_sheet(layout, tmp_path / "markers.pdf", dpi=dpi)  # one file, one page per sheet
    assert pdf.read_bytes().startswith(b"%PDF")
    with pytest.raises(RealSetupError, match=r"must end in \.png or \.pdf"):
        write_sheet(layout, tmp_path / "markers.jpg")


def test_bad_marker_layouts_are_refused():
    with pytest.raises(RealSetupError, match="used twice"):
        MarkerLayout.build({"lifting_0": 3}, [3], [40, 41, 42, 43], (1.0, 0.5))
    with pytest.raises(RealSetupError, match="unknown marker dictionary 'DICT_4X4'"):
        MarkerLayout.build({"lifting_0": 3}, [], [40, 41, 42, 43], (1.0, 0.5), dictionary="DICT_4X4")
    with pytest.raises(RealSetupError, match=r"not in DICT_4X4_50 \(valid: 0..49\)"):
        MarkerLayout.build({"lifting_0": 60}, [], [40, 41, 42, 43], (1.0, 0.5))
    with pytest.raises(RealSetupError, match="four corner marker ids"):
        MarkerLayout.build({"lifting_0": 1}, [], [40, 41], (1.0, 0.5))


def test_the_filter_drops_a_misread_jump_but_follows_a_real_move():
    f = PoseFilter()
    f.update({7: Pose(0.0, 0.0, 0.0, time=0.0)})
    f.update({7: Pose(0.5, 0.0, 0.0, time=0.1)})  # 5 m/s: a misread
    assert f.latest(7).x == 0.0
    for k in range(3):
        f.update({7: Pose(0.5, 0.0, 0.0, time=0.2 + 0.1 * k)})  # it stays there: it was moved (carried, put back)
    assert f.latest(7).x == pytest.approx(0.5)
    f.update({7: Pose(0.52, 0.0, 0.0, time=0.6)})
    assert 0.5 < f.latest(7).x < 0.52  # smoothed
    assert f.age(7, now=1.6) == pytest.approx(1.0)
    assert f.age(8, now=1.6) == math.inf
