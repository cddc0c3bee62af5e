"""Rigid 2D transforms fitted to point correspondences: RANSAC, then least squares.

Two floor frames (two cameras', or a camera's and the site's) differ by a rotation and a
translation only. Both are metric (a bundle's calibration puts metres on the floor), so a
fitted scale would be an error: it would absorb a calibration's scale error into the map
and make maps chained through several cameras disagree. OpenCV's
`estimateAffinePartial2D` (RANSAC) picks the inliers, but it fits a similarity (scale
included), so the transform is then refitted to the inliers without scale: Kabsch /
Umeyama in closed form, a 2x2 SVD in numpy (scipy's `Rotation.align_vectors` solves the
same problem in 3D, but scipy is not in the gateway install, where registration runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry.polygon import Pose2D
from nerfoot.geometry.types import Points2

MIN_POINTS = 3
"""Fewest correspondences a fit takes: two fix a rigid transform, a third leaves a residual
to judge it by."""
_RANSAC_ITERS = 2000
_RANSAC_CONFIDENCE = 0.999


@dataclass(frozen=True)
class RigidFit:
    """A rigid transform `T_b_a` fitted to points `a` (frame a) and `b` (frame b)."""

    transform: Pose2D
    """`T_b_a`: maps frame a's points into frame b"""
    inliers: npt.NDArray[np.bool_]
    """(N,) the correspondences the final least-squares fit used"""
    residuals_m: npt.NDArray[np.float64]
    """(N,) |T_b_a a_i - b_i| of every correspondence, metres"""

    @property
    def inlier_count(self) -> int:
        """How many correspondences the fit used."""
        return int(self.inliers.sum())

    @property
    def rms_m(self) -> float:
        """Root mean square residual over the inliers, metres."""
        return float(np.sqrt(np.mean(self.residuals_m[self.inliers] ** 2)))

    @property
    def max_m(self) -> float:
        """Largest residual over the inliers, metres."""
        return float(self.residuals_m[self.inliers].max())

    spread_m: float = 0.0
    """RMS distance of the inliers from their centroid, metres: the rotation's lever arm
    (points a few centimetres apart fix no heading)"""


def kabsch_2d(a: Points2, b: Points2) -> Pose2D:
    """The rigid transform T minimising sum |T a_i - b_i|^2 over (N, 2) point sets
    (Umeyama's method without scale; a reflection is never returned)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = 1.0 if np.linalg.det(Vt.T @ U.T) >= 0 else -1.0
    R = Vt.T @ np.diag([1.0, d]) @ U.T
    t = cb - R @ ca
    return Pose2D(float(t[0]), float(t[1]), math.atan2(float(R[1, 0]), float(R[0, 0])))


def fit_rigid(a: Points2, b: Points2, threshold_m: float) -> RigidFit:
    """`T_b_a` from correspondences a_i <-> b_i (N, 2): RANSAC inliers (residual within
    `threshold_m`), the rigid least-squares fit to them, the inliers chosen once more by
    that rigid fit and refitted (the similarity's inliers are not quite the rigid one's).
    Deterministic (OpenCV's RANSAC seeds its own generator on every call). ValueError with
    fewer than `MIN_POINTS` correspondences or inliers."""
    a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)  # OpenCV takes no strides
    b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 2)
    if len(a) != len(b):
        raise ValueError(f"{len(a)} points against {len(b)}")
    if len(a) < MIN_POINTS:
        raise ValueError(f"{len(a)} correspondences, a fit needs {MIN_POINTS}")
    _, mask = cv2.estimateAffinePartial2D(
        a,
        b,
        method=cv2.RANSAC,
        ransacReprojThreshold=threshold_m,
        maxIters=_RANSAC_ITERS,
        confidence=_RANSAC_CONFIDENCE,
        refineIters=0,
    )
    if mask is None:
        raise ValueError("RANSAC found no transform")
    ransac = mask.ravel().astype(bool)
    _enough(ransac, threshold_m)
    first = kabsch_2d(a[ransac], b[ransac])
    inliers = np.linalg.norm(first.apply(a) - b, axis=1) <= threshold_m
    _enough(inliers, threshold_m)
    transform = kabsch_2d(a[inliers], b[inliers])
    residuals = np.linalg.norm(transform.apply(a) - b, axis=1)
    used = a[inliers]
    spread = float(np.sqrt(np.mean(np.sum((used - used.mean(axis=0)) ** 2, axis=1))))
    return RigidFit(transform, inliers, residuals, spread)


def _enough(inliers: npt.NDArray[np.bool_], threshold_m: float) -> None:
    """ValueError unless at least `MIN_POINTS` correspondences are inliers."""
    if inliers.sum() < MIN_POINTS:
        raise ValueError(
            f"{int(inliers.sum())} of {len(inliers)} correspondences agree within "
            f"{threshold_m} m, a fit needs {MIN_POINTS}"
        )
