"""The true robot against the room: contact and clearance of its collision shapes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D
from nerfoot.sim.contact import TOUCH_M, RoomContact, collision_footprint
from tests.sim.tiny_room import HALF_LENGTH_M, HALF_WIDTH_M, tiny_room, write_crate

# The wall slabs are convex hulls, which pybullet keeps a 1 mm skin around.
SKIN_M = 0.001


def test_clearance_to_a_wall_and_contact(tmp_path: Path) -> None:
    _, config = tiny_room(tmp_path)
    with RoomContact(config, str(write_crate(tmp_path))) as contact:
        # front face 5 cm from the wall at x = 1.5 (the cabinet is at y > 0.4)
        near = Pose2D(1.5 - HALF_LENGTH_M - 0.05, -0.5, 0.0)
        assert contact.clearance(near) == pytest.approx(0.05 - SKIN_M, abs=1e-3)
        assert not contact.touches(near)
        # turned by 90 degrees, its side is 15 cm from the x wall
        turned = Pose2D(near.x, near.y, math.pi / 2)
        assert contact.clearance(turned) == pytest.approx(
            HALF_LENGTH_M + 0.05 - HALF_WIDTH_M - SKIN_M, abs=1e-3
        )
        touching = Pose2D(1.5 - HALF_LENGTH_M, -0.5, 0.0)
        assert contact.touches(touching)
        through = Pose2D(1.5 - HALF_LENGTH_M + 0.1, -0.5, 0.0)
        assert contact.clearance(through) < 0.0
        assert contact.clearance(Pose2D(-0.5, -0.3, 0.0), within_m=0.2) == math.inf


def test_furniture_is_an_obstacle(tmp_path: Path) -> None:
    _, config = tiny_room(tmp_path)
    with RoomContact(config, str(write_crate(tmp_path))) as contact:
        # the cabinet spans x 0.6..1.2, y 0.4..0.8: the crate 3 cm below its front face
        below = Pose2D(0.9, 0.4 - HALF_WIDTH_M - 0.03, 0.0)
        assert contact.clearance(below) == pytest.approx(0.03, abs=TOUCH_M)
        assert contact.touches(Pose2D(0.9, 0.4 - HALF_WIDTH_M + 0.01, 0.0))


def test_collision_footprint_is_the_floor_projection(tmp_path: Path) -> None:
    fp = collision_footprint(str(write_crate(tmp_path)))
    lo, hi = fp.points.min(axis=0), fp.points.max(axis=0)
    half = np.array([HALF_LENGTH_M, HALF_WIDTH_M])
    # the outline covers the box and stays within 1.5 rays (2 mm apart) of it
    assert np.all(hi >= half) and np.all(lo <= -half)
    np.testing.assert_allclose(hi, half, atol=3e-3)
    np.testing.assert_allclose(lo, -half, atol=3e-3)
    assert fp.area == pytest.approx(4 * HALF_LENGTH_M * HALF_WIDTH_M, rel=0.02)


def test_a_robot_without_collision_shapes_is_refused(tmp_path: Path, box_urdf: Path) -> None:
    _, config = tiny_room(tmp_path)
    with pytest.raises(InputError, match=r"boxbot\.urdf: the robot has no collision shapes"):
        RoomContact(config, str(box_urdf))
