"""The one footprint polygon type, robot poses on the floor, and polygon rasterisation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from nerfoot.geometry.camera import Camera
from nerfoot.geometry.floor import floor_to_image
from nerfoot.geometry.masks import disk
from nerfoot.geometry.types import Mat3, Mat4, Pixels, Points2

_SUBPIXEL_BITS = 4
FOOTPRINT_GAP_M = 0.02
"""A footprint is the robot's top-view outline with gaps narrower than this closed: a
planning outline (a slit a few mm wide between a wheel and the chassis is no floor a
planner can use); wider concavities are real floor and stay."""


@dataclass(frozen=True)
class Pose2D:
    """A robot pose on the floor: position (metres) and heading (radians, from floor x, CCW)."""

    x: float
    y: float
    yaw: float

    def matrix(self) -> Mat3:
        """The 3x3 SE(2) matrix mapping robot-frame (x, y, 1) to the floor frame."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    def apply(self, xy: npt.ArrayLike) -> Points2:
        """Robot-frame points (N, 2) to the floor frame."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        out: Points2 = p @ R.T + np.array([self.x, self.y])
        return out

    @classmethod
    def from_matrix(cls, M: npt.ArrayLike) -> Pose2D:
        """The pose of a 3x3 SE(2) matrix (its rotation part taken as a rotation)."""
        m = np.asarray(M, dtype=np.float64)
        return cls(float(m[0, 2]), float(m[1, 2]), float(np.arctan2(m[1, 0], m[0, 0])))

    def compose(self, other: Pose2D) -> Pose2D:
        """`self * other`: with self as `T_a_b` and other as `T_b_c`, the pose `T_a_c`
        (other's frame carried into self's), yaw wrapped to (-pi, pi]."""
        return Pose2D.from_matrix(self.matrix() @ other.matrix())

    def inverse(self) -> Pose2D:
        """The inverse transform: `T_b_a` from `T_a_b`."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return Pose2D(
            float(-(c * self.x + s * self.y)),
            float(s * self.x - c * self.y),
            float(np.arctan2(-s, c)),
        )


@dataclass(frozen=True, eq=False)
class Footprint:
    """A robot's outline on the floor: a simple counter-clockwise polygon, metres, robot frame."""

    points: Points2

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        if len(pts) < 3 or not np.all(np.isfinite(pts)):
            raise ValueError("a footprint needs at least 3 finite points")
        poly = ShapelyPolygon(pts)
        if not poly.is_valid or poly.area <= 0.0:
            raise ValueError("footprint polygon is self-intersecting or has no area")
        if not poly.exterior.is_ccw:
            pts = pts[::-1].copy()
        object.__setattr__(self, "points", pts)

    @classmethod
    def from_json(cls, obj: Any) -> Footprint:
        """From a `[[x, y], ...]` list (the SPEC's `polygon_m` / `footprint_m`)."""
        return cls(np.asarray(obj, dtype=np.float64))

    @classmethod
    def rectangle(cls, x_min: float, x_max: float, y_min: float, y_max: float) -> Footprint:
        """An axis-aligned rectangle in the robot frame."""
        return cls(np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]]))

    def to_json(self) -> list[list[float]]:
        """The `[[x, y], ...]` list of SPEC."""
        return [[float(x), float(y)] for x, y in self.points]

    def shapely(self) -> ShapelyPolygon:
        """This polygon as a shapely geometry (for exact areas, unions, distances)."""
        return ShapelyPolygon(self.points)

    @property
    def area(self) -> float:
        """Area in square metres."""
        return float(self.shapely().area)

    def bounding_box(self) -> Footprint:
        """The axis-aligned box around the footprint in the robot frame."""
        (x0, y0), (x1, y1) = self.points.min(axis=0), self.points.max(axis=0)
        return Footprint.rectangle(float(x0), float(x1), float(y0), float(y1))

    def at(self, pose: Pose2D) -> Points2:
        """The polygon's vertices on the floor with the robot at `pose`."""
        return pose.apply(self.points)

    def iou(self, other: Footprint) -> float:
        """Intersection over union of the two polygons (exact)."""
        a, b = self.shapely(), other.shapely()
        union = a.union(b).area
        return float(a.intersection(b).area / union) if union > 0 else 0.0

    def hausdorff(self, other: Footprint) -> float:
        """Hausdorff distance between the two outlines, metres."""
        return float(shapely.hausdorff_distance(self.shapely().exterior, other.shapely().exterior))

    def densified(self, step: float) -> Points2:
        """Vertices with extra points so that no edge is longer than `step` metres."""
        out = []
        n = len(self.points)
        for i in range(n):
            a, b = self.points[i], self.points[(i + 1) % n]
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
            t = np.arange(k)[:, None] / k
            out.append(a + t * (b - a))
        dense: Points2 = np.concatenate(out, axis=0)
        return dense


def rasterize(polygon_px: npt.ArrayLike, width: int, height: int) -> npt.NDArray[np.uint8]:
    """Fill a pixel polygon (N, 2) into a (height, width) uint8 mask, 255 inside (sub-pixel)."""
    mask = np.zeros((height, width), dtype=np.uint8)
    pts = np.asarray(polygon_px, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        return mask
    fixed = np.round(pts * (1 << _SUBPIXEL_BITS)).astype(np.int64)
    limit = 1 << 28  # keep far-away vertices inside OpenCV's integer range
    fixed = np.clip(fixed, -limit, limit).astype(np.int32)
    cv2.fillPoly(mask, [fixed.reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)
    return mask


def close_gaps(mask: npt.ArrayLike, gap_px: float) -> npt.NDArray[np.bool_]:
    """A top-view mask with gaps narrower than `gap_px` pixels closed (FOOTPRINT_GAP_M).

    Morphological closing with a disc of about `gap_px` pixels across; the mask is padded
    first, so parts at its border close as anywhere else (OpenCV's erosion would keep them).
    """
    m = np.asarray(mask).astype(bool).astype(np.uint8)
    r = max(1, round(gap_px / 2.0))
    padded = cv2.copyMakeBorder(m, r + 1, r + 1, r + 1, r + 1, cv2.BORDER_CONSTANT, value=0)
    closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, disk(r))
    return np.asarray(closed[r + 1 : -(r + 1), r + 1 : -(r + 1)] > 0)


def footprint_pixels(
    footprint: Footprint, pose: Pose2D, camera: Camera, T_cam_floor: Mat4, step: float = 0.01
) -> Pixels:
    """The footprint at `pose` in image pixels, edges densified so lens distortion bends them."""
    floor_pts = pose.apply(footprint.densified(step))
    return floor_to_image(camera, T_cam_floor, floor_pts)


def footprint_mask(
    footprint: Footprint, pose: Pose2D, camera: Camera, T_cam_floor: Mat4, step: float = 0.01
) -> npt.NDArray[np.uint8]:
    """The SPEC footprint mask: the floor outline at `pose` filled in the camera image."""
    px = footprint_pixels(footprint, pose, camera, T_cam_floor, step)
    return rasterize(px, camera.width, camera.height)
