"""A stand-in renderer: the robot's URDF drawn by the simulator's pybullet renderer.

Used for development and tests before (or instead of) a trained field: the segmentation
buffer gives the exact alpha. The robot is placed with its lowest point on the floor and
its base origin on the spin axis, as in SPEC's robot frame.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import pybullet as pb
import pybullet_data

from nerfoot.geometry import Camera, Footprint
from nerfoot.geometry.types import Mat4
from nerfoot.sim.render import Light, render
from trainer.dataset.renderer import RGB, Alpha

log = logging.getLogger(__name__)


class PybulletRenderer:
    """Renders a URDF robot (default: pybullet's bundled Husky) alone, on black."""

    def __init__(self, urdf: str = "husky/husky.urdf") -> None:
        self._client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._client)
        self._body = pb.loadURDF(urdf, physicsClientId=self._client)
        lo, _ = self._aabb()
        pb.resetBasePositionAndOrientation(
            self._body, [0.0, 0.0, -lo[2]], [0, 0, 0, 1], physicsClientId=self._client
        )
        lo, hi = self._aabb()
        self.height_m = float(hi[2] - lo[2])
        self.footprint = Footprint.rectangle(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        """The box around the robot seen from above (this stand-in's footprint label)."""

    def _aabb(self) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        links = range(-1, pb.getNumJoints(self._body, physicsClientId=self._client))
        boxes = [pb.getAABB(self._body, j, physicsClientId=self._client) for j in links]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def __call__(self, camera: Camera, T_cam_robot: Mat4) -> tuple[RGB, Alpha]:
        """Render the robot at this camera (lens distortion is ignored by this stand-in)."""
        frame = render(self._client, camera, T_cam_robot, Light())
        alpha = (frame.segmentation == self._body).astype(np.float32)
        rgb = frame.bgr[..., ::-1].astype(np.float32) / 255.0 * alpha[..., None]
        return rgb, alpha

    def close(self) -> None:
        """Disconnect from pybullet."""
        pb.disconnect(physicsClientId=self._client)
