"""Silhouettes as signed distance fields, and visual-hull queries against a spin model.

A 3D point is inside the visual hull when it projects inside every silhouette. With
signed distances (pixels, positive inside) the test becomes a smooth score: the minimum
signed distance over the views, which the floor search and the refinement both use.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, apply, disk, invert
from trainer.poses.spin import SpinModel

Points = npt.NDArray[np.float64]
_REMAP_COLS = 4096


def signed_distance(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Signed distance to the silhouette's edge, pixels: positive inside, negative outside."""
    m = mask.astype(np.uint8)
    inside = cv2.distanceTransform(m, cv2.DIST_L2, 5)
    outside = cv2.distanceTransform(1 - m, cv2.DIST_L2, 5)
    out: npt.NDArray[np.float32] = (inside - outside).astype(np.float32)
    # The edge lies half a pixel beyond the last pixel inside.
    out -= np.float32(0.5) * np.sign(out)
    return out


@dataclass
class Silhouettes:
    """The masks of a capture, with signed distance fields built on demand."""

    masks: npt.NDArray[np.bool_]
    camera: Camera

    def __post_init__(self) -> None:
        self._sdf: dict[int, npt.NDArray[np.float32]] = {}

    def sdf(self, frame: int) -> npt.NDArray[np.float32]:
        """Signed distance field of `frame`'s silhouette."""
        if frame not in self._sdf:
            self._sdf[frame] = signed_distance(self.masks[frame])
        return self._sdf[frame]

    def sample(self, frame: int, uv: Points) -> npt.NDArray[np.float32]:
        """Signed distance at pixels `uv` (N, 2), bilinear; very negative off the image."""
        field = self.sdf(frame)
        h, w = field.shape
        n = len(uv)
        # cv2.remap wants maps under 32767 rows: lay the points out 4096 to a row.
        cols = _REMAP_COLS
        rows = max(1, -(-n // cols))
        flat = np.full((rows * cols, 2), -1e4, dtype=np.float32)
        flat[:n] = uv
        flat[~np.isfinite(flat).all(axis=1)] = -1e4
        out = cv2.remap(
            field,
            flat.reshape(rows, cols, 2),
            None,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-float(max(h, w)),
        )
        return np.asarray(out, dtype=np.float32).ravel()[:n]

    def bottom_pixels(self, frame: int, columns: int = 48, open_px: int = 2) -> Points:
        """The lowest silhouette pixel of evenly spaced image columns: where it meets the floor.

        The silhouette is first opened by a disk of `open_px`: specks and spikes under the
        robot (the edge of its cast shadow taken for robot) would otherwise set the floor.
        """
        m = self.masks[frame]
        if open_px > 0:
            m = cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_OPEN, disk(open_px)) > 0
        cols = np.flatnonzero(m.any(axis=0))
        if len(cols) == 0:
            return np.zeros((0, 2))
        pick = cols[np.linspace(0, len(cols) - 1, min(columns, len(cols))).astype(int)]
        rows = m.shape[0] - 1 - np.argmax(m[::-1, pick], axis=0)
        return np.column_stack([pick, rows + 0.5]).astype(np.float64)

    def contour_pixels(self, frame: int, count: int = 120) -> Points:
        """About `count` points evenly spaced along the silhouette's outer contour (pixels)."""
        m = self.masks[frame].astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return np.zeros((0, 2))
        c = np.asarray(max(contours, key=cv2.contourArea), dtype=np.float64).reshape(-1, 2)
        pick = np.linspace(0, len(c) - 1, min(count, len(c))).astype(int)
        out: Points = c[pick]
        return out


def hull_depth(
    points_robot: Points, model: SpinModel, sil: Silhouettes, views: Sequence[int]
) -> npt.NDArray[np.float32]:
    """For robot-frame points (N, 3): the minimum signed distance over the views (pixels)."""
    depth = np.full(len(points_robot), np.inf, dtype=np.float32)
    for v in views:
        uv = sil.camera.project(apply(model.T_cam_robot(v), points_robot))
        depth = np.minimum(depth, sil.sample(v, uv))
    return depth


def pixel_rays_robot(
    model: SpinModel, camera: Camera, frame: int, uv: Points
) -> tuple[Points, Points]:
    """Origin (3,) and unit directions (N, 3) in the robot frame of rays through pixels."""
    T = invert(model.T_cam_robot(frame))
    dirs: Points = camera.unproject(uv) @ T[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origin: Points = T[:3, 3].copy()
    return origin, dirs


def ray_cylinder_span(
    origin: Points, dirs: Points, radius: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Where rays enter and leave the vertical cylinder of `radius` about the robot's z axis."""
    a = dirs[:, 0] ** 2 + dirs[:, 1] ** 2
    b = 2.0 * (origin[0] * dirs[:, 0] + origin[1] * dirs[:, 1])
    c = origin[0] ** 2 + origin[1] ** 2 - radius**2
    disc = np.maximum(b * b - 4 * a * c, 0.0)
    root = np.sqrt(disc)
    t0 = (-b - root) / (2 * a)
    t1 = (-b + root) / (2 * a)
    near: npt.NDArray[np.float64] = np.maximum(t0, 0.0)
    far: npt.NDArray[np.float64] = np.maximum(t1, 0.0)
    return near, far
