"""A tiny analytic scene for the field's tests: a box robot spinning in front of a camera.

The robot is a union of axis-aligned boxes with checkered, per-box colours, ray-cast
exactly, on a textured floor; its footprint is known in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, Footprint, look_at
from nerfoot.geometry.transforms import make_transform, rot_z
from trainer.nerf.training_views import Views

BOXES = np.array(
    [
        [-0.30, -0.20, 0.06, 0.30, 0.20, 0.26],
        [-0.28, -0.26, 0.00, -0.12, -0.20, 0.14],
        [0.12, -0.26, 0.00, 0.28, -0.20, 0.14],
        [-0.28, 0.20, 0.00, -0.12, 0.26, 0.14],
        [0.12, 0.20, 0.00, 0.28, 0.26, 0.14],
        [-0.10, -0.10, 0.26, 0.10, 0.10, 0.36],
    ]
)
COLOURS = np.array(
    [
        [0.85, 0.65, 0.1],
        [0.15, 0.15, 0.15],
        [0.15, 0.15, 0.15],
        [0.2, 0.2, 0.2],
        [0.2, 0.2, 0.2],
        [0.8, 0.1, 0.1],
    ]
)
FOOTPRINT = Footprint(np.array([[-0.3, -0.26], [0.3, -0.26], [0.3, 0.26], [-0.3, 0.26]]))
"""The union of the boxes seen from above (the wheels stick out to +-0.26 in y)."""


@dataclass
class Scene:
    """Views of the spinning robot plus its truth."""

    views: Views
    truth_poses: npt.NDArray[np.float64]
    T_cam_floor: npt.NDArray[np.float64]


def _cast(
    origins: npt.NDArray[np.float64], dirs: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    n = len(dirs)
    best = np.full(n, np.inf)
    colour = np.zeros((n, 3))
    inv = 1.0 / np.where(np.abs(dirs) < 1e-12, 1e-12, dirs)
    for box, c in zip(BOXES, COLOURS, strict=True):
        t0 = (box[:3] - origins) * inv
        t1 = (box[3:] - origins) * inv
        near = np.minimum(t0, t1).max(axis=1)
        far = np.maximum(t0, t1).min(axis=1)
        hit = (far > near) & (near > 0) & (near < best)
        p = origins[hit] + near[hit, None] * dirs[hit]
        checker = (np.floor(p[:, 0] * 20) + np.floor(p[:, 1] * 20) + np.floor(p[:, 2] * 20)) % 2
        colour[hit] = c * (0.7 + 0.3 * checker[:, None])
        best[hit] = near[hit]
    robot = np.isfinite(best)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -origins[:, 2] / dirs[:, 2]
    floor = ~robot & (s > 0)
    q = origins[floor] + s[floor, None] * dirs[floor]
    tile = (np.floor(q[:, 0] * 4) + np.floor(q[:, 1] * 4)) % 2
    colour[floor] = 0.35 + 0.15 * tile[:, None]
    colour[~robot & ~floor] = [0.5, 0.6, 0.7]
    return colour, robot


def make_scene(frames: int = 24, width: int = 80, height: int = 60, spins: int = 1) -> Scene:
    """Render `frames` views of the robot spinning `spins` times in front of one camera."""
    f = 0.9 * width
    camera = Camera(width, height, f, f, (width - 1) / 2, (height - 1) / 2)
    T_cam_floor = look_at([1.6, 0.0, 1.1], [0.0, 0.0, 0.15])
    v, u = np.mgrid[0:height, 0:width]
    d_cam = camera.unproject(np.stack([u.ravel(), v.ravel()], axis=1))
    images, masks, poses = [], [], []
    for i in range(frames):
        yaw = 2 * np.pi * spins * i / frames
        T_floor_robot = make_transform(rot_z(yaw), np.zeros(3))
        T_cam_robot = T_cam_floor @ T_floor_robot
        T_robot_cam = np.linalg.inv(T_cam_robot)
        dirs = d_cam @ T_robot_cam[:3, :3].T
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        origins = np.broadcast_to(T_robot_cam[:3, 3], dirs.shape)
        colour, robot = _cast(origins, dirs)
        images.append((colour.reshape(height, width, 3) * 255).round().astype(np.uint8))
        masks.append(robot.reshape(height, width))
        poses.append(T_cam_robot)
    truth = np.stack(poses)
    views = Views(camera, list(range(frames)), np.stack(images), np.stack(masks), truth.copy())
    return Scene(views, truth, T_cam_floor)
