"""The floor keeps room for the robot's pose error in the image: a few pixels, which span
more floor far from the camera (`floor_metres_per_pixel`, `DrivableFloor.allowing`, the
box check's erosion, and which figure a camera's floor allows for)."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from shapely.geometry import box

from edge_runtime.config import CameraConfig
from edge_runtime.planner import DrivableFloor
from edge_runtime.planner.bench import CAMERA, HUSKY, HUSKY_HEIGHT_M
from edge_runtime.planner.boxcheck import BoxChecker
from edge_runtime.planner.sweepcheck import SweepChecker
from edge_runtime.robot_planners import UNMEASURED_POSE_ERROR_PX, pose_error_px
from nerfoot.formats.bundle import Bundle
from nerfoot.geometry import Camera, Pose2D, floor_metres_per_pixel, floor_to_image, look_at

pytestmark = pytest.mark.gateway

EYE = np.array([-3.0, 0.0, 2.6])
T_OBLIQUE = look_at(EYE, np.array([2.0, 0.0, 0.0]))
ROOM = box(-1.0, -2.0, 6.0, 2.0)


def test_a_pixel_spans_the_floor_the_camera_sees_through_it() -> None:
    down = Camera(640, 480, 400.0, 400.0, 319.5, 239.5)
    T_down = look_at(np.array([0.0, 0.0, 2.0]), np.zeros(3), up=np.array([1.0, 0.0, 0.0]))
    assert floor_metres_per_pixel(down, T_down, [[0.0, 0.0]])[0] == pytest.approx(2.0 / 400.0)
    near, far = floor_metres_per_pixel(CAMERA, T_OBLIQUE, [[0.0, 0.0], [4.0, 0.0]])
    assert far > 2.5 * near  # foreshortened along the ray, farther away
    assert np.isnan(floor_metres_per_pixel(CAMERA, T_OBLIQUE, [[-5.0, 0.0]])[0])  # behind
    # a step of that many metres along the ray moves the image point by about a pixel
    p = np.array([[4.0, 0.0]])
    step = floor_to_image(CAMERA, T_OBLIQUE, p + np.array([far, 0.0])) - floor_to_image(
        CAMERA, T_OBLIQUE, p
    )
    assert np.linalg.norm(step) == pytest.approx(1.0, rel=0.05)


def test_the_floor_keeps_more_room_where_a_pixel_is_more_floor() -> None:
    floor = DrivableFloor.from_polygons([ROOM], resolution=0.02)
    assert floor.allowing(CAMERA, T_OBLIQUE, 0.0) is floor
    seen = floor.allowing(CAMERA, T_OBLIQUE, 3.0)
    assert seen.pose_error_px == 3.0 and seen.region is floor.region
    assert np.array_equal(seen.clearance, floor.clearance)  # the floor itself is the same
    points = np.array([[0.5, 1.0], [4.5, 1.0]])
    z = (points[:, 0] - seen.origin[0] + 1j * (points[:, 1] - seen.origin[1])) / 0.02
    allowance = seen.allowance_grid(z)
    expected = 3.0 * floor_metres_per_pixel(CAMERA, T_OBLIQUE, points)
    np.testing.assert_allclose(allowance, expected, rtol=0.05)
    assert allowance[1] > 2.0 * allowance[0]  # far from the camera, more floor
    assert np.all(floor.allowance_grid(z) == 0.0)
    behind = DrivableFloor.from_polygons([box(-9.0, -1.0, -7.0, 1.0)], resolution=0.02)
    assert np.all(behind.allowing(CAMERA, T_OBLIQUE, 1.0).allowance == np.inf)


def _admitted(floor: DrivableFloor, poses: np.ndarray) -> np.ndarray:
    """The planner's check of a robot at rest at each pose (N, 3)."""
    still = np.repeat(poses[:, None, :], 2, axis=1)
    safe: np.ndarray = (
        SweepChecker(HUSKY, floor.resolution)
        .check(floor, still, np.zeros((len(poses), 1)), 0.0)
        .safe
    )
    return safe


def test_a_robot_seen_off_by_the_error_is_still_on_the_floor() -> None:
    """A pose admitted with the allowance stays on the floor where the robot may truly be;
    without it, some such poses would leave the floor."""
    floor = DrivableFloor.from_polygons([ROOM], resolution=0.02)
    error_px = 4.0
    seen = floor.allowing(CAMERA, T_OBLIQUE, error_px)
    rng = np.random.default_rng(0)
    poses = rng.uniform([-0.5, -1.6, -np.pi], [5.5, 1.6, np.pi], size=(600, 3))
    admitted = _admitted(seen, poses)
    assert admitted.sum() > 50 and np.all(_admitted(floor, poses)[admitted])
    off = 0
    for x, y, yaw in poses[_admitted(floor, poses)]:
        reach = error_px * float(floor_metres_per_pixel(CAMERA, T_OBLIQUE, [[x, y]])[0])
        inside = [
            floor.contains(HUSKY.at(Pose2D(x + reach * np.cos(a), y + reach * np.sin(a), yaw)))
            for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
        ]
        off += not all(inside)
        assert all(inside) or not _admitted(seen, np.array([[x, y, yaw]]))[0]
    assert off > 0


def test_the_box_check_keeps_the_same_pixels_from_the_edge() -> None:
    floor = DrivableFloor.from_polygons([ROOM], resolution=0.02)
    checker = BoxChecker(HUSKY, HUSKY_HEIGHT_M, CAMERA, T_OBLIQUE)
    drivable = floor.image_mask(CAMERA, T_OBLIQUE)
    xs = np.linspace(0.0, 5.5, 300)
    poses = np.stack([np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])] * 2, axis=1)
    exact = checker.check(poses, drivable).safe
    allowing = checker.check(poses, drivable, 3.0).safe
    assert not np.any(allowing & ~exact)  # never more
    assert allowing.sum() < exact.sum()  # and the farthest are no longer


def _camera(pose_error: float | None = None) -> CameraConfig:
    return CameraConfig.model_validate(
        {
            "source": "x",
            "calibration": "cam0",
            "robots": ["r1"],
            "floor": {"polygons": [[[0, 0], [1, 0], [1, 1]]]},
            "pose_error_px": pose_error,
        }
    )


def test_the_config_then_the_bundle_then_a_pixel(
    bundle: Bundle, caplog: pytest.LogCaptureFixture
) -> None:
    calib = bundle.camera("cam0")
    measured = replace(calib, pose_error_px=2.5)
    assert pose_error_px(_camera(0.7), measured) == 0.7
    assert pose_error_px(_camera(), measured) == 2.5
    with caplog.at_level(logging.WARNING):
        assert pose_error_px(_camera(), replace(calib, pose_error_px=None)) == (
            UNMEASURED_POSE_ERROR_PX
        )
    assert "no measured pose error" in caplog.text
