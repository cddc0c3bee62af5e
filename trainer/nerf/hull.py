"""The visual hull of the robot, carved from the masks: where the field may have density.

A voxel is kept when it projects inside the (dilated) mask in all but a small fraction of
the views that see it; the tolerance keeps the hull whole under pose and mask errors.
The robot box is first found on a coarse grid over a generous region around the spin axis,
then carved again, finer, inside that box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, disk
from trainer.nerf.plane import Poses

log = logging.getLogger(__name__)

FLOOR_SLACK_M = 0.06
"""The hull may reach this far below the floor (z = 0) of stage poses' robot frame: that
floor is estimated from silhouettes, and the field must keep the wheels' bottoms even
where it was placed a few centimetres too high (stage nerf then stands the field on the
real contact, `trainer.nerf.floor`)."""

Masks = npt.NDArray[np.bool_]
"""(N, H, W) robot silhouettes"""


@dataclass(frozen=True)
class Hull:
    """Occupancy (nz, ny, nx) on a regular grid whose first/last voxel centres are the box."""

    box_min: npt.NDArray[np.float64]
    box_max: npt.NDArray[np.float64]
    occupancy: npt.NDArray[np.bool_]

    def centres(self) -> npt.NDArray[np.float64]:
        """Voxel centres (nz, ny, nx, 3)."""
        return grid_points(self.box_min, self.box_max, self.occupancy.shape)


def grid_points(
    box_min: npt.NDArray[np.float64], box_max: npt.NDArray[np.float64], shape: tuple[int, ...]
) -> npt.NDArray[np.float64]:
    """Voxel centres (nz, ny, nx, 3) of a grid spanning [box_min, box_max] (inclusive)."""
    nz, ny, nx = shape
    xs = np.linspace(box_min[0], box_max[0], nx)
    ys = np.linspace(box_min[1], box_max[1], ny)
    zs = np.linspace(box_min[2], box_max[2], nz)
    z, y, x = np.meshgrid(zs, ys, xs, indexing="ij")
    return np.stack([x, y, z], axis=-1)


def carve(
    points: npt.NDArray[np.float64],
    masks: Masks,
    poses: Poses,
    camera: Camera,
    *,
    dilate_px: int,
    tolerance: float,
) -> npt.NDArray[np.bool_]:
    """Which points (M, 3) of the robot frame lie inside the visual hull of the masks."""
    kernel = disk(dilate_px)
    seen = np.zeros(len(points), np.int32)
    outside = np.zeros(len(points), np.int32)
    for mask, T in zip(masks, poses, strict=True):
        grown = cv2.dilate(mask.astype(np.uint8), kernel) > 0
        uv = camera.project_from(T, points)
        uv = np.round(np.where(np.isfinite(uv), uv, -1.0)).astype(np.int64)
        u, v = uv[:, 0], uv[:, 1]
        ok = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
        seen += ok
        outside += ok & ~grown[np.clip(v, 0, camera.height - 1), np.clip(u, 0, camera.width - 1)]
    return (seen > 0) & (outside <= tolerance * np.maximum(seen, 1))


def search_region(
    masks: Masks, poses: Poses, camera: Camera
) -> tuple[npt.NDArray[np.float64], ...]:
    """A generous box around the spin axis that must contain the robot.

    Its half-width is the largest mask extent seen, converted to metres at the camera's
    distance from the axis: the robot can be no wider than its own silhouette.
    """
    dists = np.linalg.norm(np.stack([-T[:3, :3].T @ T[:3, 3] for T in poses]), axis=1)
    extents = []
    for mask, d in zip(masks, dists, strict=True):
        ys, xs = np.nonzero(mask)
        if len(xs):
            extents.append(max(np.ptp(xs), np.ptp(ys)) * d / min(camera.fx, camera.fy))
    half = 0.75 * float(max(extents)) if extents else 1.0
    return np.array([-half, -half, -FLOOR_SLACK_M]), np.array([half, half, 1.5 * half])


def visual_hull(
    masks: Masks,
    poses: Poses,
    camera: Camera,
    *,
    shape_res: int,
    dilate_px: int,
    tolerance: float,
    margin: float,
    max_views: int,
) -> Hull:
    """Carve the hull: find the robot's box coarsely, then carve at `shape_res` voxels along
    the box's longest side."""
    pick = np.linspace(0, len(masks) - 1, min(max_views, len(masks))).round().astype(int)
    masks, poses = masks[pick], poses[pick]
    lo, hi = search_region(masks, poses, camera)
    coarse_shape = (40, 64, 64)
    pts = grid_points(lo, hi, coarse_shape).reshape(-1, 3)
    inside = carve(pts, masks, poses, camera, dilate_px=dilate_px, tolerance=tolerance)
    if not inside.any():
        raise ValueError("the visual hull is empty: masks and poses do not agree")
    cell = (hi - lo) / (np.array(coarse_shape[::-1]) - 1)
    box_min = np.maximum(pts[inside].min(axis=0) - cell - margin, lo)
    box_max = pts[inside].max(axis=0) + cell + margin
    box_min[2] = max(box_min[2], -FLOOR_SLACK_M)
    extent = box_max - box_min
    n = np.maximum(4, np.round(shape_res * extent / extent.max())).astype(int)
    shape = (int(n[2]), int(n[1]), int(n[0]))
    fine = grid_points(box_min, box_max, shape).reshape(-1, 3)
    occupancy = carve(fine, masks, poses, camera, dilate_px=dilate_px, tolerance=tolerance).reshape(
        shape
    )
    log.info(
        "visual hull: box %s .. %s m, %d of %d voxels kept",
        np.round(box_min, 3).tolist(),
        np.round(box_max, 3).tolist(),
        int(occupancy.sum()),
        occupancy.size,
    )
    return Hull(box_min, box_max, occupancy)
