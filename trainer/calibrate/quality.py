"""How well the bundle's robot, at the calibrated poses, explains the capture's masks."""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, Footprint, mask_iou
from nerfoot.geometry.types import Mat4

FOOTPRINT_STEP_M = 0.01
"""Edge length the footprint is densified to before projection (lens distortion bends edges)."""


def prism_silhouette(
    footprint: Footprint, height_m: float, camera: Camera, T_cam_robot: Mat4
) -> npt.NDArray[np.bool_]:
    """The image of the footprint extruded to `height_m` (the bundle's robot as a prism):
    its bottom, top and every side face filled."""
    ring = footprint.densified(FOOTPRINT_STEP_M)
    n = len(ring)
    bottom = np.column_stack([ring, np.zeros(n)])
    top = np.column_stack([ring, np.full(n, height_m)])
    px = camera.project_from(T_cam_robot, np.concatenate([bottom, top]))
    mask = np.zeros((camera.height, camera.width), np.uint8)
    if not np.all(np.isfinite(px)):
        return mask.astype(bool)
    low, high = px[:n], px[n:]
    nxt = np.roll(np.arange(n), -1)
    sides = np.stack([low, low[nxt], high[nxt], high], axis=1)
    for face in (low, high, *sides):
        # One face per call: fillPoly given several contours leaves their overlaps empty.
        cv2.fillPoly(mask, [np.round(face).astype(np.int32)], 1)
    return mask.astype(bool)


def prism_iou(
    footprint: Footprint,
    height_m: float,
    camera: Camera,
    poses: Mapping[int, Mat4],
    masks: npt.NDArray[np.bool_],
) -> dict[str, float]:
    """Mean and lowest IoU, over the posed frames, of the bundle's prism against the masks
    (an upper part narrower than the footprint keeps it below 1 on a right robot)."""
    ious = [
        mask_iou(prism_silhouette(footprint, height_m, camera, T), masks[f])
        for f, T in sorted(poses.items())
    ]
    return {"prism_iou_mean": round(float(np.mean(ious)), 4), "prism_iou_min": round(min(ious), 4)}
