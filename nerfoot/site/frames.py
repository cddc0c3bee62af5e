"""A camera's floor frame as the simulator knows it and as a bundle calibrated it.

A trained or calibrated bundle puts a camera's floor frame where its capture put it (the
spin's axis, its first heading), a few centimetres and a degree from the simulator's. The
daemon sees the floor and the robot through the bundle's calibration, so such a rigid
offset is no error to it, but the truth must be carried into the daemon's frame (and
goals out of it) through the image, where both frames meet.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nerfoot.formats.bundle import BundleCamera
from nerfoot.geometry import Pose2D, floor_homography, floor_to_image, image_to_floor
from nerfoot.sim.world import SimWorld

F64 = npt.NDArray[np.float64]


def true_calibration(world: SimWorld, camera: str) -> BundleCamera:
    """The camera as the simulator knows it: what a perfectly calibrated bundle holds."""
    intrinsics, _ = world.cameras[camera]
    T = world.T_cam_floor(camera)
    return BundleCamera(camera, intrinsics, T, floor_homography(intrinsics.K, T))


def through_the_image(poses: F64, source: BundleCamera, target: BundleCamera) -> F64:
    """Floor poses (N, 3) of `source`'s floor frame as `target` sees them: each pose's
    centre and a point 10 cm ahead of it to pixels through `source`, back to the floor
    through `target`. With the true camera as source and a bundle's as target, these are
    the poses the daemon fits to a robot standing at the true ones: a rigid error of the
    bundle's floor frame (where its origin and x axis were put) is no error, as in the
    daemon, which sees the floor and the robot through the same calibration; what stays is
    the calibration's distortion of the floor (tilt, height)."""
    ahead = poses[:, :2] + 0.1 * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    p0, p1 = (
        image_to_floor(
            target.camera, target.T_cam_floor, floor_to_image(source.camera, source.T_cam_floor, q)
        )
        for q in (poses[:, :2], ahead)
    )
    yaw = np.arctan2(p1[:, 1] - p0[:, 1], p1[:, 0] - p0[:, 0])
    return np.column_stack([p0, yaw])


def carried(pose: Pose2D, source: BundleCamera, target: BundleCamera) -> Pose2D:
    """One floor pose of `source`'s frame in `target`'s (`through_the_image`)."""
    x, y, yaw = through_the_image(np.array([[pose.x, pose.y, pose.yaw]]), source, target)[0]
    return Pose2D(float(x), float(y), float(yaw))
