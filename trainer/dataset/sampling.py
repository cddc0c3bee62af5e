"""Where the synthetic camera and the robot are: viewpoints and floor poses to render."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydantic import Field

from nerfoot.geometry import Camera, Pose2D, image_to_floor, invert, look_at
from nerfoot.geometry.transforms import make_transform, rot_z
from nerfoot.geometry.types import Mat4, Points3
from trainer.dataset.renderer import image_box
from trainer.pipeline.settings import Settings


class ViewJitter(Settings):
    """How far generalisation viewpoints stray from the capture camera."""

    height_scale: tuple[float, float] = Field(
        default=(0.7, 1.4),
        description="camera height multiplied by a factor in this range",
    )
    tilt_deg: float = Field(
        default=12.0,
        description="camera pitch changed by up to this many degrees",
    )
    roll_deg: float = Field(default=3.0, description="camera roll up to this many degrees")
    focal_scale: tuple[float, float] = Field(
        default=(0.8, 1.25),
        description="focal length multiplied by a factor in this range (field of view)",
    )


def jitter_view(
    rng: np.random.Generator, camera: Camera, T_cam_floor: Mat4, jitter: ViewJitter
) -> tuple[Camera, Mat4]:
    """Another camera over the same floor: other height, tilt, roll and field of view."""
    T_floor_cam = invert(T_cam_floor)
    eye = T_floor_cam[:3, 3].copy()
    fwd = T_floor_cam[:3, 2]
    pitch = float(np.arcsin(np.clip(-fwd[2], -1, 1)))
    yaw = float(np.arctan2(fwd[1], fwd[0]))
    pitch = float(
        np.clip(pitch + np.radians(rng.uniform(-jitter.tilt_deg, jitter.tilt_deg)), 0.25, 1.45)
    )
    eye[2] *= rng.uniform(*jitter.height_scale)
    direction = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
    T = look_at(eye, eye + direction)
    roll = np.radians(rng.uniform(-jitter.roll_deg, jitter.roll_deg))
    T = make_transform(rot_z(roll), np.zeros(3)) @ T
    f = rng.uniform(*jitter.focal_scale)
    return replace(camera, fx=camera.fx * f, fy=camera.fy * f), T


def robot_transform(pose: Pose2D) -> Mat4:
    """`T_floor_robot` of a robot standing at `pose`."""
    return make_transform(rot_z(pose.yaw), np.array([pose.x, pose.y, 0.0]))


def sample_pose(
    rng: np.random.Generator,
    camera: Camera,
    T_cam_floor: Mat4,
    corners: Points3,
    *,
    min_box_px: float,
    min_visible: float = 0.85,
    tries: int = 50,
) -> Pose2D | None:
    """A random robot pose on the floor in view: a random pixel's floor point, a random
    heading, kept when the robot's box is at least `min_box_px` pixels tall and mostly
    (`min_visible` of its box) inside the image. None when no try succeeded."""
    for _ in range(tries):
        uv = np.array([[rng.uniform(0, camera.width - 1), rng.uniform(0, camera.height - 1)]])
        xy = image_to_floor(camera, T_cam_floor, uv)[0]
        if not np.all(np.isfinite(xy)):
            continue
        pose = Pose2D(float(xy[0]), float(xy[1]), float(rng.uniform(-np.pi, np.pi)))
        T_cam_robot = T_cam_floor @ robot_transform(pose)
        px = camera.project_from(T_cam_robot, corners)
        if not np.all(np.isfinite(px)):
            continue
        full = np.ptp(px[:, 0]) * np.ptp(px[:, 1])
        box = image_box(camera, T_cam_robot, corners)
        if box is None or full <= 0:
            continue
        x0, y0, x1, y1 = box
        if (x1 - x0) * (y1 - y0) < min_visible * full or np.ptp(px[:, 1]) < min_box_px:
            continue
        return pose
    return None
