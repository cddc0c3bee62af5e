"""Synthetic camera images of flat robots on a drivable floor, for tests and benchmarks.

The floor polygons are painted grey on a blue background, each robot's footprint red with
its front part yellow (what `edge_runtime.synthetic.model` segments). Everything is
projected through the geometry core, so the images agree with the bundle's calibration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry import box

from edge_runtime.synthetic.model import BODY_RGB, FLOOR_RGB, MARKER_RGB
from nerfoot.geometry import Camera, Footprint, Pose2D, floor_to_image, look_at
from nerfoot.geometry.polygon import rasterize
from nerfoot.geometry.types import Mat4, Points2

BACKGROUND_RGB = (40, 60, 170)
_STEP_M = 0.05


def default_camera() -> tuple[Camera, Mat4]:
    """A 640x480 CCTV-like camera 2.6 m up, 2 m behind the floor origin, looking at it."""
    camera = Camera(width=640, height=480, fx=457.0, fy=457.0, cx=319.5, cy=239.5)
    T_cam_floor = look_at(eye=(-2.0, 0.0, 2.6), target=(1.0, 0.0, 0.0))
    return camera, T_cam_floor


def front_part(footprint: Footprint, fraction: float = 0.3) -> Footprint:
    """The front `fraction` of the footprint along x (painted as the heading marker)."""
    x0, y0 = footprint.points.min(axis=0)
    x1, y1 = footprint.points.max(axis=0)
    cut = x1 - fraction * (x1 - x0)
    part = footprint.shapely().intersection(box(cut, y0 - 1, x1 + 1, y1 + 1))
    assert isinstance(part, ShapelyPolygon)
    return Footprint(np.asarray(part.exterior.coords[:-1]))


def _densify(poly: Points2, step: float) -> Points2:
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (np.arange(k)[:, None] / k) * (b - a))
    return np.concatenate(out)


@dataclass
class SyntheticScene:
    """One camera's view: drivable floor polygons (floor frame) and robots drawn on it."""

    camera: Camera
    T_cam_floor: Mat4
    floor: Sequence[Points2]
    footprint: Footprint

    def __post_init__(self) -> None:
        self._base = np.zeros((self.camera.height, self.camera.width, 3), np.uint8)
        self._base[:] = BACKGROUND_RGB[::-1]
        for poly in self.floor:
            self._paint(self._base, np.asarray(poly, np.float64), FLOOR_RGB)
        self._front = front_part(self.footprint)

    def _paint(
        self, image: npt.NDArray[np.uint8], floor_poly: Points2, rgb: tuple[int, ...]
    ) -> None:
        px = floor_to_image(self.camera, self.T_cam_floor, _densify(floor_poly, _STEP_M))
        px = px[np.all(np.isfinite(px), axis=1)]
        if len(px) < 3:
            return
        # rasterise only the polygon's bounding window: a robot is a small part of the image
        u0, v0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - 1, 0)
        u1 = min(int(np.ceil(px[:, 0].max())) + 2, self.camera.width)
        v1 = min(int(np.ceil(px[:, 1].max())) + 2, self.camera.height)
        if u1 <= u0 or v1 <= v0:
            return
        mask = rasterize(px - (u0, v0), u1 - u0, v1 - v0)
        image[v0:v1, u0:u1][mask > 0] = rgb[::-1]

    def render(self, poses: Sequence[Pose2D]) -> npt.NDArray[np.uint8]:
        """A BGR image with a robot at each of `poses`."""
        image = self._base.copy()
        for pose in poses:
            self._paint(image, self.footprint.at(pose), BODY_RGB)
            self._paint(image, self._front.at(pose), MARKER_RGB)
        return image

    def paint_robot(
        self, image: npt.NDArray[np.uint8], pose: Pose2D, rgb: tuple[int, int, int]
    ) -> None:
        """Paint one robot's whole footprint in a single colour (fault injection)."""
        self._paint(image, self.footprint.at(pose), rgb)

    def write_video(self, path: str, poses: Sequence[Pose2D], fps: float) -> None:
        """Write one frame per pose as a video file OpenCV can read back (MJPG in .avi)."""
        writer = cv2.VideoWriter(
            path, cv2.VideoWriter.fourcc(*"MJPG"), fps, (self.camera.width, self.camera.height)
        )
        try:
            for pose in poses:
                writer.write(self.render([pose]))
        finally:
            writer.release()
