"""Anchor the spin model in the world: floor, metric scale and forward direction.

- Floor: the plane perpendicular to the spin axis through the robot's lowest point. The
  robot stands on the floor, so the floor is the highest plane below which the visual hull
  may be cut without uncovering any silhouette: for the lowest silhouette pixel of each
  image column, the ray's first point inside the hull of the other views is a robot point,
  and the lowest of those points (a robust low percentile) lies on the floor.
- Scale: from `scale.camera_height_m` (camera centre above that floor), or from
  `scale.robot_length_m` (the hull's extent along the robot's forward axis).
- Forward: at `facing_camera_frame` the robot's front points at the camera (heading 0);
  without it, the hull's longer horizontal axis, and the caller says so.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from trainer.poses.silhouettes import (
    Silhouettes,
    hull_depth,
    pixel_rays_robot,
    ray_cylinder_span,
)
from trainer.poses.spin import SpinModel, wrap

log = logging.getLogger(__name__)

INSIDE_TOL_PX = 0.75
"""A point within this distance outside a silhouette still counts as inside (mask noise)."""
LOW_PERCENTILE = 5.0
"""Of the bottom rays' hull-entry heights. Lower ones follow the few rays whose silhouette
still reaches under the robot (a missed patch of cast shadow): on simulated Husky
captures the 1st percentile put the floor 2-19 cm low with estimated masks, the 5th was
within 0.2-1.6 cm above the true floor, with estimated and with true masks (a round
wheel's silhouette bottom is its tangent point, above the floor, in most views)."""


def robot_radius(model: SpinModel, sil: Silhouettes, views: Sequence[int]) -> float:
    """A radius about the axis that contains the robot, from the silhouettes' widths."""
    depth = float(np.linalg.norm(model.axis_floor))
    widths = []
    for v in views:
        cols = np.flatnonzero(sil.masks[v].any(axis=0))
        if len(cols):
            widths.append(cols[-1] - cols[0] + 1)
    half = 0.5 * max(widths) if widths else 0.25 * sil.camera.width
    return 1.3 * half * depth / sil.camera.fx


def place_floor(
    model: SpinModel, sil: Silhouettes, views: Sequence[int], samples: int = 160
) -> SpinModel:
    """Move `axis_floor` along the axis onto the floor (any scale: lengths in model units)."""
    radius = robot_radius(model, sil, views)
    heights: list[npt.NDArray[np.float64]] = []
    for v in views:
        uv = sil.bottom_pixels(v)
        if len(uv) == 0:
            continue
        origin, dirs = pixel_rays_robot(model, sil.camera, v, uv)
        t0, t1 = ray_cylinder_span(origin, dirs, radius)
        steps = np.linspace(0.0, 1.0, samples)
        ts = t0[:, None] + (t1 - t0)[:, None] * steps[None, :]
        pts = origin + ts[..., None] * dirs[:, None, :]
        others = [w for w in views if w != v]
        depth = hull_depth(pts.reshape(-1, 3), model, sil, others).reshape(ts.shape)
        inside = depth >= -INSIDE_TOL_PX
        hit = inside.any(axis=1)
        first = np.argmax(inside, axis=1)
        z = pts[np.arange(len(uv)), first, 2]
        heights.append(z[hit & (t1 > t0)])
    if not heights or not np.concatenate(heights).size:
        raise ValueError("no silhouette ray meets the visual hull: cannot place the floor")
    z_floor = float(np.percentile(np.concatenate(heights), LOW_PERCENTILE))
    log.debug("floor %.4f below the model's axis point (model units)", -z_floor)
    return replace(model, axis_floor=model.axis_floor + z_floor * model.up)


def hull_points(
    model: SpinModel, sil: Silhouettes, views: Sequence[int], cells: int = 48
) -> npt.NDArray[np.float64]:
    """Centres of the visual-hull voxels above the floor (robot frame, model units)."""
    radius = robot_radius(model, sil, views)
    height = model.camera_height
    xs = np.linspace(-radius, radius, cells)
    zs = np.linspace(0.0, min(height * 0.8, 2.0 * radius), cells // 2)
    grid = np.stack(np.meshgrid(xs, xs, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[np.hypot(grid[:, 0], grid[:, 1]) <= radius]
    depth = hull_depth(grid, model, sil, views)
    out: npt.NDArray[np.float64] = grid[depth >= -INSIDE_TOL_PX]
    return out


def longer_axis_heading(points: npt.NDArray[np.float64]) -> float:
    """Heading (robot frame, radians) of the hull's longer horizontal principal axis."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    major = vecs[:, 1]
    return float(np.arctan2(major[1], major[0]))


def extent_along(points: npt.NDArray[np.float64], heading: float) -> float:
    """Length of the hull along the horizontal direction `heading`."""
    d = points[:, 0] * np.cos(heading) + points[:, 1] * np.sin(heading)
    return float(np.percentile(d, 99.5) - np.percentile(d, 0.5))


def set_forward(model: SpinModel, facing_frame: int | None, heading: float | None) -> SpinModel:
    """Re-zero the headings: 0 at `facing_frame`, else robot x along `heading` (robot frame)."""
    if facing_frame is not None and facing_frame in model.angles:
        return model.shifted_angles(-model.angles[facing_frame])
    if heading is not None:
        return model.shifted_angles(float(wrap(heading)))
    return model
