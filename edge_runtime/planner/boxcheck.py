"""The paper's baseline check (its Fig. 1): the robot's image bounding box must stay inside
the drivable region in the image.

The robot is a prism (its footprint, `height_m` tall); at each pose its eight-or-more
corners are projected into the camera and their axis-aligned box taken, as a detector's box
would be. The box swept between two consecutive poses is covered by the box around both,
and that box must hold no pixel outside the drivable image region (one lookup in an
integral image of the forbidden pixels per box) and lie inside the image. The drivable image
region is eroded by one pixel first, so pixel quantisation cannot let the box through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from shapely.geometry import MultiPoint

from nerfoot.geometry import Camera, Footprint
from nerfoot.geometry.types import Mat4

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BoxCheckResult:
    """Per candidate: safe, and the boxes (N, K+1, 4) as (u_min, v_min, u_max, v_max)."""

    safe: npt.NDArray[np.bool_]
    boxes: F64


class BoxChecker:
    """Image-box check of one robot (footprint + height) in one camera."""

    def __init__(
        self, footprint: Footprint, height_m: float, camera: Camera, T_cam_floor: Mat4
    ) -> None:
        if not height_m > 0.0:
            raise ValueError("the box check needs the robot's height (bundle robot.height_m)")
        hull = np.asarray(MultiPoint(footprint.points).convex_hull.exterior.coords)[:-1]
        self.corners = np.concatenate(
            [np.c_[hull, np.zeros(len(hull))], np.c_[hull, np.full(len(hull), height_m)]]
        )
        self.camera = camera
        self.T_cam_floor = np.asarray(T_cam_floor, dtype=np.float64)
        self._integral: dict[
            tuple[int, int], tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]
        ] = {}

    def boxes(self, poses: F64) -> F64:
        """Image boxes (..., 4) of the robot at poses (..., 3); NaN where any corner is behind."""
        shape = poses.shape[:-1]
        p = poses.reshape(-1, 3)
        c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
        cx, cy, cz = self.corners[:, 0], self.corners[:, 1], self.corners[:, 2]
        x = cx * c - cy * s + p[:, :1]  # (poses, corners) on the floor frame
        y = cx * s + cy * c + p[:, 1:2]
        # into the camera frame elementwise: a (P*C, 3) @ (3, 3) product would go through BLAS,
        # whose threads spin and crawl on a shared gateway CPU
        R, t = self.T_cam_floor[:3, :3], self.T_cam_floor[:3, 3]
        cam = np.stack(
            [R[i, 0] * x + R[i, 1] * y + (R[i, 2] * cz + t[i]) for i in range(3)], axis=-1
        )
        uv = self.camera.project(cam.reshape(-1, 3))
        # (2, poses, corners), contiguous, so the min/max run along the last axis
        per = np.ascontiguousarray(uv.reshape(len(p), -1, 2).transpose(2, 0, 1))
        box = np.stack(
            [per[0].min(axis=1), per[1].min(axis=1), per[0].max(axis=1), per[1].max(axis=1)], axis=1
        )
        box[np.isnan(box).any(axis=1)] = np.nan
        return box.reshape(*shape, 4)

    def check(
        self, poses: F64, drivable: npt.NDArray[np.uint8], pose_error_px: float = 0.0
    ) -> BoxCheckResult:
        """Candidates' poses (N, K+1, 3) against the drivable image mask (nonzero = drivable),
        the robot possibly seen `pose_error_px` image pixels from where it is."""
        box = self.boxes(poses)
        swept = np.concatenate(
            [np.fmin(box[:, :-1, :2], box[:, 1:, :2]), np.fmax(box[:, :-1, 2:], box[:, 1:, 2:])],
            axis=2,
        )
        swept = np.where(np.isnan(box[:, :-1]) | np.isnan(box[:, 1:]), np.nan, swept)
        integral = self._forbidden_integral(drivable, math.ceil(pose_error_px))
        h, w = drivable.shape
        with np.errstate(invalid="ignore"):
            # the pixels (centres at integers) whose squares the box touches
            j0 = np.floor(swept[..., 0] + 0.5)
            i0 = np.floor(swept[..., 1] + 0.5)
            j1 = np.floor(swept[..., 2] + 0.5)
            i1 = np.floor(swept[..., 3] + 0.5)
            inside = (j0 >= 0) & (i0 >= 0) & (j1 <= w - 1) & (i1 <= h - 1)
        inside &= ~np.isnan(swept).any(axis=2)
        a = np.where(inside, i0, 0).astype(np.intp)
        b = np.where(inside, j0, 0).astype(np.intp)
        c = np.where(inside, i1, 0).astype(np.intp) + 1
        d = np.where(inside, j1, 0).astype(np.intp) + 1
        bad = integral[c, d] - integral[a, d] - integral[c, b] + integral[a, b]
        ok = inside & (bad == 0)
        return BoxCheckResult(safe=np.all(ok, axis=1), boxes=box)

    def _forbidden_integral(
        self, drivable: npt.NDArray[np.uint8], error_px: int
    ) -> npt.NDArray[np.int64]:
        cached = self._integral.get((id(drivable), error_px))
        if cached is not None and cached[0] is drivable:
            return cached[1]
        # a pixel counts as drivable only with all its neighbours (the box test works in
        # whole pixels, and this keeps a sub-pixel sliver of the robot off the floor's edge)
        # and every pixel the robot may be seen off by
        side = 3 + 2 * error_px
        eroded = cv2.erode(
            (drivable > 0).astype(np.uint8), np.ones((side, side), np.uint8), borderValue=0
        )
        forbidden = (eroded == 0).astype(np.uint8)
        integral: npt.NDArray[np.int64] = cv2.integral(forbidden, sdepth=cv2.CV_32S).astype(
            np.int64
        )
        self._integral = {(id(drivable), error_px): (drivable, integral)}
        return integral
