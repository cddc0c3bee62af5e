"""Crop windows: the window's camera sees what the cut image shows, both ways of zoom."""

from __future__ import annotations

import numpy as np
import pytest

from nerfoot.geometry import Camera, Footprint, Pose2D, look_at
from nerfoot.geometry.window import Window, prism_box, prism_corners, robot_window

CAMERA = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
T_CAM_FLOOR = look_at(np.array([-2.0, 0.0, 2.0]), np.array([1.5, 0.0, 0.0]))


@pytest.mark.parametrize("window", [Window(200.5, 150.25, 96.0), Window(100.0, 80.0, 300.0)])
def test_the_window_camera_projects_where_the_cut_image_shows(window: Window) -> None:
    size = 128
    points = np.array([[1.0, 0.2, 0.0], [1.3, -0.1, 0.3], [0.8, 0.0, 0.1]])
    full = CAMERA.project_from(T_CAM_FLOOR, points)
    crop = window.camera(CAMERA, size).project_from(T_CAM_FLOOR, points)
    mapped = np.c_[full, np.ones(len(full))] @ window.affine(size).T
    np.testing.assert_allclose(crop, mapped, atol=1e-9)
    np.testing.assert_allclose(window.to_camera(crop, size), full, atol=1e-9)


@pytest.mark.parametrize("side", [64.0, 96.0, 400.0])
def test_a_bright_spot_lands_where_the_affine_puts_it(side: float) -> None:
    image = np.zeros((480, 640, 3), np.uint8)
    image[237:244, 317:324] = 255  # a 7 px spot centred on (320, 240)
    window = Window(320.0 - 0.3 * side, 240.0 - 0.6 * side, side)
    out = window.cut(image, 128)[..., 0].astype(float)
    ys, xs = np.mgrid[0:128, 0:128]
    centre = np.array([(out * xs).sum(), (out * ys).sum()]) / out.sum()
    expected = window.affine(128) @ np.array([320.0, 240.0, 1.0])
    assert np.allclose(centre, expected, atol=0.35)


def test_outside_the_image_is_black_and_marked() -> None:
    image = np.full((480, 640, 3), 200, np.uint8)
    window = Window(-50.0, 400.0, 100.0)
    out = window.cut(image, 100)
    inside = window.inside(640, 480, 100)
    assert not inside[:, :40].any() and inside[:60, 60:].all() and not inside[90:].any()
    assert (out[~inside] < 110).all() and (out[:60, 60:] == 200).all()


def test_robot_window_margin_and_smallest_side() -> None:
    w = robot_window((100.0, 100.0, 200.0, 150.0), margin=0.25, min_side_px=64.0)
    assert w.side == pytest.approx(150.0) and (w.u0, w.v0) == pytest.approx((75.0, 50.0))
    small = robot_window((10.0, 10.0, 20.0, 14.0), margin=0.25, min_side_px=64.0)
    assert small.side == 64.0 and small.u0 + 32.0 == pytest.approx(15.0)


def test_prism_box_holds_every_pose() -> None:
    corners = prism_corners(Footprint.rectangle(-0.3, 0.3, -0.2, 0.2), 0.4)
    one = prism_box(CAMERA, T_CAM_FLOOR, corners, [Pose2D(1.0, 0.0, 0.0)])
    both = prism_box(CAMERA, T_CAM_FLOOR, corners, [Pose2D(1.0, 0.0, 0.0), Pose2D(1.3, 0.2, 1.0)])
    assert one is not None and both is not None
    assert both[0] <= one[0] and both[1] <= one[1] and both[2] >= one[2] and both[3] >= one[3]
    assert prism_box(CAMERA, T_CAM_FLOOR, corners, [Pose2D(-3.0, 0.0, 0.0)]) is None
