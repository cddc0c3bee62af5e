"""The geometry core shared by the trainer, the gateway and the simulator.

Conventions (SPEC): robot frame x forward, y left, z up; camera frame OpenCV (x right,
y down, z forward); `T_a_b` maps points in frame b to frame a; pixel (u, v) = (column,
row) with the centre of pixel (0, 0) at (0, 0). Arrays carry their shape in the type
alias names: `Points3` is (N, 3), `Pixels` is (N, 2), `Mat4` is (4, 4).
"""

from nerfoot.geometry.camera import Camera
from nerfoot.geometry.floor import (
    camera_yaw_on_floor,
    floor_homography,
    floor_metres_per_pixel,
    floor_to_image,
    heading_in_camera,
    image_to_floor,
    pixel_rays,
    rays_hit_floor,
)
from nerfoot.geometry.masks import ccr, disk, has_footprint, mask_iou
from nerfoot.geometry.polygon import Footprint, Pose2D
from nerfoot.geometry.transforms import (
    apply,
    invert,
    look_at,
    make_transform,
    rot_x,
    rot_y,
    rot_z,
    rotvec_to_matrix,
)

__all__ = [
    "Camera",
    "Footprint",
    "Pose2D",
    "apply",
    "camera_yaw_on_floor",
    "ccr",
    "disk",
    "floor_homography",
    "floor_metres_per_pixel",
    "floor_to_image",
    "has_footprint",
    "heading_in_camera",
    "image_to_floor",
    "invert",
    "look_at",
    "make_transform",
    "mask_iou",
    "pixel_rays",
    "rays_hit_floor",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotvec_to_matrix",
]
