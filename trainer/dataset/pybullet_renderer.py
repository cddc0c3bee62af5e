"""A stand-in renderer: the simulator's robot (URDF) drawn by its pybullet renderer.

Used for development and tests before (or instead of) a trained field: the segmentation
buffer gives the exact alpha. The robot stands as the simulator places it (SPEC robot
frame: origin on the floor under the URDF root, lowest point on the floor), and its
footprint and height are the simulator's truth.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pybullet as pb

from nerfoot.geometry import Camera
from nerfoot.geometry.types import Mat4
from nerfoot.sim.render import Light, render
from nerfoot.sim.robots import load_body, robot_model
from trainer.dataset.renderer import RGB, Alpha

log = logging.getLogger(__name__)


class PybulletRenderer:
    """Renders a robot (`husky` or a URDF path) alone, on black."""

    def __init__(self, robot: str = "husky") -> None:
        model = robot_model(robot)
        self.footprint = model.footprint
        self.height_m = model.height_m
        self._client = pb.connect(pb.DIRECT)
        self._body = load_body(self._client, model.urdf, (0.0, 0.0, model.ground_offset_m))

    @classmethod
    def for_work(cls, work: Path) -> PybulletRenderer:
        """The default robot (Husky), whatever the work folder: a stand-in for the field."""
        del work
        return cls()

    def __call__(self, camera: Camera, T_cam_robot: Mat4) -> tuple[RGB, Alpha]:
        """Render the robot at this camera (lens distortion is ignored by this stand-in)."""
        frame = render(self._client, camera, T_cam_robot, Light())
        alpha = (frame.segmentation == self._body).astype(np.float32)
        rgb = frame.bgr[..., ::-1].astype(np.float32) / 255.0 * alpha[..., None]
        return rgb, alpha

    def close(self) -> None:
        """Disconnect from pybullet."""
        pb.disconnect(physicsClientId=self._client)
