"""Square windows of a camera image around a robot: what the crop segmenter sees.

The gateway runs its crop model (bundle `model.roi`) on a window around each tracked
robot, resized to the model's square input, and the trainer renders its crop dataset
through the same windows, so the model meets in training the scales and placements that
tracking produces. A window is a square in camera pixels (pixel-centre convention of the
geometry core: pixel (0, 0) is centred at (0, 0)); the part of it outside the image is
black, in the gateway and in the dataset alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry.camera import Camera
from nerfoot.geometry.polygon import Footprint, Pose2D
from nerfoot.geometry.transforms import make_transform, rot_z
from nerfoot.geometry.types import Mat4, Pixels

Box = tuple[float, float, float, float]
"""(u0, v0, u1, v1) pixel box in camera pixels, exclusive end"""


@dataclass(frozen=True)
class Window:
    """A square window [u0, u0 + side) x [v0, v0 + side) of a camera image, camera pixels."""

    u0: float
    v0: float
    side: float

    def scale(self, size: int) -> float:
        """Window pixels per camera pixel at a `size` x `size` output."""
        return size / self.side

    def affine(self, size: int) -> npt.NDArray[np.float64]:
        """The 2x3 map of camera pixels to pixels of the `size` x `size` window image
        (pixel centres kept, as `Camera.resized`)."""
        s = self.scale(size)
        return np.array([[s, 0.0, (0.5 - self.u0) * s - 0.5], [0.0, s, (0.5 - self.v0) * s - 0.5]])

    def to_camera(self, uv: npt.ArrayLike, size: int) -> Pixels:
        """Pixels (N, 2) of the `size` window image back to camera pixels."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        s = self.scale(size)
        out: Pixels = (p + 0.5) / s - 0.5 + np.array([self.u0, self.v0])
        return out

    def camera(self, camera: Camera, size: int) -> Camera:
        """The camera whose `size` x `size` image is this window of `camera`'s (a crop and
        a zoom: the same lens, the principal point moved, the focal length scaled)."""
        s = self.scale(size)
        return camera.crop(self.u0, self.v0, size, size, (s, s))

    def cut(self, image: npt.NDArray[np.uint8], size: int) -> npt.NDArray[np.uint8]:
        """The window of `image` at `size` x `size`, bilinear, black where it leaves the
        image. A window that shrinks is low-passed first (a Gaussian of half a window
        pixel, over the window's part of the image only), so fine texture does not alias:
        `warpAffine` has no area interpolation."""
        s = self.scale(size)
        M = self.affine(size)
        src = image
        if s < 1.0:
            h, w = image.shape[:2]
            pad = int(np.ceil(2.0 / s))
            x0, y0 = max(0, int(self.u0) - pad), max(0, int(self.v0) - pad)
            x1 = min(w, int(np.ceil(self.u0 + self.side)) + pad)
            y1 = min(h, int(np.ceil(self.v0 + self.side)) + pad)
            if x1 <= x0 or y1 <= y0:
                return np.zeros((size, size, *image.shape[2:]), np.uint8)
            src = np.asarray(cv2.GaussianBlur(image[y0:y1, x0:x1], (0, 0), 0.5 / s), np.uint8)
            M = M.copy()
            M[:, 2] += M[:, :2] @ np.array([x0, y0], np.float64)
        out = cv2.warpAffine(
            src,
            M,
            (size, size),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        return np.asarray(out, dtype=np.uint8)

    def inside(self, width: int, height: int, size: int) -> npt.NDArray[np.bool_]:
        """(size, size) whether each window pixel shows the `width` x `height` image."""
        ones = np.full((height, width), 255, np.uint8)
        return np.asarray(self.cut(ones, size) > 127)


def robot_window(box: Box, margin: float, min_side_px: float) -> Window:
    """The window around a robot's pixel `box`: centred on it, its side the box's longer
    side plus `margin` of it on each side, and at least `min_side_px` (which bounds the
    zoom of a small or far robot)."""
    u0, v0, u1, v1 = box
    side = max(max(u1 - u0, v1 - v0) * (1.0 + 2.0 * margin), min_side_px, 1.0)
    cu, cv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    return Window(cu - 0.5 * side, cv - 0.5 * side, side)


def prism_corners(footprint: Footprint, height_m: float) -> npt.NDArray[np.float64]:
    """The 8 corners (8, 3), robot frame, of the footprint's bounding box x the height."""
    lo, hi = footprint.points.min(axis=0), footprint.points.max(axis=0)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, height_m)]
    )


def prism_box(
    camera: Camera,
    T_cam_floor: Mat4,
    corners: npt.NDArray[np.float64],
    poses: list[Pose2D],
) -> Box | None:
    """The pixel box of the robot's prism `corners` standing at each of `poses` (all of
    them: a box of where the robot may be), not clipped to the image; None when a corner
    is behind the camera."""
    pts = []
    for p in poses:
        T = T_cam_floor @ make_transform(rot_z(p.yaw), np.array([p.x, p.y, 0.0]))
        pts.append(camera.project_from(T, corners))
    px = np.concatenate(pts)
    if not np.all(np.isfinite(px)):
        return None
    return (
        float(px[:, 0].min()),
        float(px[:, 1].min()),
        float(px[:, 0].max()) + 1.0,
        float(px[:, 1].max()) + 1.0,
    )
