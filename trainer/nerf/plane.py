"""Pose algebra without torch: the spin ("plane") model fitted to poses, rotation errors.

Used by the field's plane optimiser and by the evaluations, which must run where torch
is not installed.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.transforms import invert, make_transform, rot_z
from nerfoot.geometry.types import Mat4

Poses = npt.NDArray[np.float64]
"""(N, 4, 4) stack of T_cam_robot"""


def yaw_of(R: npt.NDArray[np.float64]) -> float:
    """The rotation angle about z of a rotation that is (nearly) about z."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def mean_rotation(Rs: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Chordal mean of rotations (N, 3, 3): the nearest rotation to their average."""
    U, _, Vt = np.linalg.svd(Rs.mean(axis=0))
    R: npt.NDArray[np.float64] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return R


def fit_plane(poses: Poses, iterations: int = 5) -> tuple[Mat4, npt.NDArray[np.float64]]:
    """The shared camera pose `T_cam_floor` and spin angles (N,) that best explain `poses`
    as a camera circling the robot frame's z axis (alternating averages, from frame 0)."""
    T_cf = poses[0].copy()
    yaws = np.zeros(len(poses))
    for _ in range(iterations):
        for i, T in enumerate(poses):
            yaws[i] = yaw_of(T_cf[:3, :3].T @ T[:3, :3])
        unspun = np.stack(
            [T @ make_transform(rot_z(-y), np.zeros(3)) for T, y in zip(poses, yaws, strict=True)]
        )
        T_cf = make_transform(mean_rotation(unspun[:, :3, :3]), unspun[:, :3, 3].mean(axis=0))
    return T_cf, yaws


def rotation_errors_deg(
    estimated: Poses, truth: Poses, align: bool = True
) -> npt.NDArray[np.float64]:
    """Per-frame rotation error (degrees) between two pose stacks (N, 4, 4).

    With `align`, a single global rotation is first removed (the gauge freedom of a field
    and its poses turning together), as trajectory evaluations do.
    """
    Re, Rt = estimated[:, :3, :3], truth[:, :3, :3]
    G = mean_rotation(np.einsum("nji,njk->nik", Rt, Re)) if align else np.eye(3)
    rel = np.einsum("nij,jk,nlk->nil", Re, G.T, Rt)
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    out: npt.NDArray[np.float64] = np.degrees(np.arccos(cos))
    return out


def camera_height_tilt(T_cam_floor: Mat4) -> tuple[float, float]:
    """Camera centre height above the floor (m) and optical-axis tilt below horizontal (deg)."""
    T = np.asarray(T_cam_floor, dtype=np.float64)
    height = float(invert(T)[2, 3])
    axis_z = float(T[2, 2])  # z (up) component of the optical axis, in the floor frame
    return height, float(np.degrees(np.arcsin(np.clip(-axis_z, -1.0, 1.0))))


def spin_axis(poses: Poses) -> npt.NDArray[np.float64]:
    """Where the spin axis meets the floor (x, y) in the robot frame: the centre of the
    circle the camera centres draw around the robot (algebraic least-squares circle fit)."""
    centres = np.stack([invert(T)[:3, 3] for T in poses])
    x, y = centres[:, 0], centres[:, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    out: npt.NDArray[np.float64] = np.asarray(sol[:2], dtype=np.float64) / 2.0
    return out


def rescale_robot_frame(poses: Poses, origin: npt.ArrayLike, factor: float = 1.0) -> Poses:
    """The same poses in a robot frame with its origin moved to `origin` (old coordinates)
    and every length multiplied by `factor` (p' = factor (p - origin)): each camera's
    translation scales with the scene, so the images are unchanged."""
    c = np.asarray(origin, dtype=np.float64)
    out: Poses = poses.copy()
    out[:, :3, 3] = factor * (poses[:, :3, 3] + poses[:, :3, :3] @ c)
    return out
