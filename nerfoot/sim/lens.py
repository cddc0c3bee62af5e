"""Lens distortion for simulated cameras: render a wider pinhole view, then warp it.

The warp asks `Camera.undistort_pixels` where each distorted output pixel looks in the
ideal pinhole image, so simulated images follow exactly the camera model the trainer and
the gateway use.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera

log = logging.getLogger(__name__)

_MAX_GROWTH = 2.0
"""The pinhole canvas is at most this many times the output size per side."""


@dataclass(frozen=True, eq=False)
class LensWarp:
    """Maps a pinhole render (`render_camera`) to the distorted image of `camera`."""

    camera: Camera
    render_camera: Camera
    map_x: npt.NDArray[np.float32] | None
    map_y: npt.NDArray[np.float32] | None

    @classmethod
    def for_camera(cls, camera: Camera) -> LensWarp:
        """The warp of `camera`; an identity (no remap) for an undistorted camera."""
        pinhole = replace(camera, dist=(0.0, 0.0, 0.0, 0.0, 0.0), model="pinhole")
        if not camera.distorted:
            return cls(camera, pinhole, None, None)
        vs, us = np.mgrid[0 : camera.height, 0 : camera.width]
        uv = np.stack([us.ravel(), vs.ravel()], axis=1).astype(np.float64)
        ideal = camera.undistort_pixels(uv)
        lo = np.floor(ideal.min(axis=0)) - 2.0
        hi = np.ceil(ideal.max(axis=0)) + 2.0
        size = np.array([camera.width, camera.height], dtype=np.float64)
        centre = np.array([camera.cx, camera.cy])
        lo = np.maximum(lo, centre - _MAX_GROWTH * size / 2.0)
        hi = np.minimum(hi, centre + _MAX_GROWTH * size / 2.0)
        width, height = int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1
        render_camera = pinhole.crop(float(lo[0]), float(lo[1]), width, height)
        shifted = (ideal - lo).astype(np.float32)
        map_x = shifted[:, 0].reshape(camera.height, camera.width)
        map_y = shifted[:, 1].reshape(camera.height, camera.width)
        log.debug("lens warp: pinhole canvas %dx%d for %dx%d", width, height, *size.astype(int))
        return cls(camera, render_camera, map_x, map_y)

    def image(self, bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """Warp a colour render (bilinear)."""
        if self.map_x is None or self.map_y is None:
            return bgr
        out = cv2.remap(
            bgr, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        return np.asarray(out, dtype=np.uint8)

    def labels(self, seg: npt.NDArray[np.int32]) -> npt.NDArray[np.int32]:
        """Warp a segmentation buffer (nearest neighbour, ids kept exactly)."""
        if self.map_x is None:
            return seg
        return self._nearest(seg.astype(np.float32), -1.0).astype(np.int32)

    def depth(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Warp a depth buffer (nearest neighbour; outside the render is far, 1.0)."""
        return self._nearest(depth.astype(np.float32), 1.0)

    def _nearest(self, buf: npt.NDArray[np.float32], outside: float) -> npt.NDArray[np.float32]:
        if self.map_x is None or self.map_y is None:
            return buf
        out = cv2.remap(
            buf,
            self.map_x,
            self.map_y,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=outside,
        )
        return np.asarray(out, dtype=np.float32)
