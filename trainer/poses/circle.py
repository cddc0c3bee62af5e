"""Fit the spin model to an SfM reconstruction (in SfM units; the scale comes later).

In the SfM frame (attached to the robot) the camera centres lie on a circle around the
spin axis, and the relative rotation between any two frames is a rotation about that
axis. The axis direction is the mean rotation axis of well-separated frame pairs, its
position the centre of the circle the camera centres trace, and each frame's heading the
negated azimuth of its camera centre about the axis.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.transforms import matrix_to_rotvec
from trainer.poses.sfm import SfmResult
from trainer.poses.spin import SpinModel

log = logging.getLogger(__name__)

MIN_PAIR_ANGLE = np.deg2rad(15.0)


@dataclass(frozen=True)
class CircleFit:
    """The spin model in SfM units (floor not yet placed) and how well the circle fits."""

    model: SpinModel
    """`axis_floor` is the circle centre on the axis (at the camera's height), SfM units."""
    radius: float
    residual_rel: float
    """RMS distance of camera centres from the circle, relative to its radius."""
    arc_deg: float
    """How much of a turn the registered frames span."""


def _axis_direction(sfm: SfmResult) -> npt.NDArray[np.float64]:
    """Mean rotation axis (SfM frame) of pairs of registered frames far enough apart."""
    frames = sfm.frames
    axes = []
    step = max(1, len(frames) // 60)
    sub = frames[::step]
    for i, f in enumerate(sub):
        for g in sub[i + 1 :]:
            rv = matrix_to_rotvec(sfm.R[f].T @ sfm.R[g])
            angle = float(np.linalg.norm(rv))
            if MIN_PAIR_ANGLE < angle < np.pi - MIN_PAIR_ANGLE:
                axes.append(rv / angle)
    if not axes:
        raise ValueError("the registered frames do not turn enough to find the spin axis")
    a = np.array(axes)
    ref = a[0]
    a = a * np.sign(a @ ref)[:, None]
    # Principal direction: robust to the sign flips of near-opposite axes.
    _, _, vt = np.linalg.svd(a, full_matrices=False)
    axis: npt.NDArray[np.float64] = vt[0] / np.linalg.norm(vt[0])
    return axis


def _fit_circle_2d(xy: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], float]:
    """Least-squares circle (Kasa's algebraic fit): centre (2,) and radius."""
    A = np.column_stack([2.0 * xy, np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = sol[:2]
    radius = float(np.sqrt(max(sol[2] + centre @ centre, 1e-12)))
    return centre, radius


def fit_circle(sfm: SfmResult) -> CircleFit:
    """The spin model in SfM units from a reconstruction with at least a few frames."""
    frames = sfm.frames
    centres = np.array([sfm.center(f) for f in frames])
    up = _axis_direction(sfm)
    # Cameras look down at the robot: up points from the robot's points towards them.
    ref_point = np.median(sfm.points, axis=0) if len(sfm.points) else centres.mean(axis=0)
    if (centres.mean(axis=0) - ref_point) @ up < 0:
        up = -up
    e1 = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(up, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    xy = np.column_stack([centres @ e1, centres @ e2])
    centre2, radius = _fit_circle_2d(xy)
    height = float(np.median(centres @ up))
    axis_point = centre2[0] * e1 + centre2[1] * e2 + height * up
    rel = xy - centre2
    azimuth = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    residual = float(np.sqrt(np.mean((np.linalg.norm(rel, axis=1) - radius) ** 2)))
    residual = float(np.hypot(residual, np.std(centres @ up - height)))
    angles = {f: float(-(a - azimuth[0])) for f, a in zip(frames, azimuth, strict=True)}
    # The same axis in the camera frame: the camera is static, so average over frames.
    up_cam = np.mean([sfm.R[f] @ up for f in frames], axis=0)
    up_cam /= np.linalg.norm(up_cam)
    axis_cam = np.mean([sfm.R[f] @ axis_point + sfm.t[f] for f in frames], axis=0)
    arc = float(np.rad2deg(azimuth.max() - azimuth.min()))
    log.info(
        "circle: radius %.3f, residual %.2f %% of radius, arc %.0f deg",
        radius,
        100 * residual / radius,
        arc,
    )
    return CircleFit(
        model=SpinModel(up=up_cam, axis_floor=axis_cam, angles=angles),
        radius=radius,
        residual_rel=residual / radius,
        arc_deg=arc,
    )
