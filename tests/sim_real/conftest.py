"""Shared setups of the real-robot tests: a small-room marker layout and a distorted overhead camera."""

from __future__ import annotations

import pytest

from sim_real.camera import Camera, Extrinsics, Intrinsics
from sim_real.markers import MarkerLayout

# A wide lens, distorted like a cheap webcam, 1 m above the small room.
DISTORTION = (-0.12, 0.03, 0.0005, -0.0003, 0.0)


@pytest.fixture(scope="session")
def layout() -> MarkerLayout:
    return MarkerLayout.build({"rescue_0": 0, "rescue_1": 1}, list(range(10, 20)), [40, 41, 42, 43], (1.0, 0.5))


@pytest.fixture(scope="session")
def camera() -> Camera:
    intrinsics = Intrinsics.from_fov(1280, 800, 80.0, DISTORTION)
    return Camera("top", intrinsics, Extrinsics.looking_down((0.02, -0.01, 1.0), 0.01))
