"""SPEC's robot heading relative to a camera."""

import numpy as np
import pytest

from nerfoot.geometry import camera_yaw_on_floor, heading_in_camera, look_at

pytestmark = pytest.mark.gateway


def test_heading_relative_to_camera_forward() -> None:
    # A camera on the floor's -x side looking along +x: its forward is floor yaw 0.
    T = look_at([-3.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    assert camera_yaw_on_floor(T) == pytest.approx(0.0, abs=1e-12)
    assert heading_in_camera(T, 0.3) == pytest.approx(0.3)
    # Looking along +y: a robot facing +x points 90 degrees clockwise of the camera forward.
    T = look_at([0.0, -3.0, 2.0], [0.0, 1.0, 0.0])
    assert camera_yaw_on_floor(T) == pytest.approx(np.pi / 2)
    assert heading_in_camera(T, 0.0) == pytest.approx(-np.pi / 2)
    assert heading_in_camera(T, -np.pi) == pytest.approx(np.pi / 2)
