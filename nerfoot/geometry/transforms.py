"""Rigid transforms as 4x4 homogeneous matrices."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.types import Mat3, Mat4, Points3


def make_transform(R: npt.ArrayLike, t: npt.ArrayLike) -> Mat4:
    """The 4x4 transform with rotation `R` (3, 3) and translation `t` (3,)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: npt.ArrayLike) -> Mat4:
    """Inverse of a rigid transform: `T_b_a` from `T_a_b`."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    return make_transform(R.T, -R.T @ T[:3, 3])


def apply(T: npt.ArrayLike, points: npt.ArrayLike) -> Points3:
    """Points (N, 3) in frame b mapped by `T_a_b` into frame a."""
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out: Points3 = p @ T[:3, :3].T + T[:3, 3]
    return out


def rot_x(angle: float) -> Mat3:
    """Rotation by `angle` radians about x."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> Mat3:
    """Rotation by `angle` radians about y."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> Mat3:
    """Rotation by `angle` radians about z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotvec_to_matrix(rotvec: npt.ArrayLike) -> Mat3:
    """Rotation matrix of an axis-angle vector (Rodrigues), as `cv2.Rodrigues` computes it."""
    w = np.asarray(rotvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(w))
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    Kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    R: Mat3 = np.eye(3) + np.sin(theta) * Kx + (1.0 - np.cos(theta)) * (Kx @ Kx)
    return R


def matrix_to_rotvec(R: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Axis-angle vector (3,) of a rotation matrix; inverse of `rotvec_to_matrix`."""
    R = np.asarray(R, dtype=np.float64)
    cos_theta = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos_theta))
    if theta < 1e-12:
        return np.zeros(3)
    if np.pi - theta < 1e-6:
        # Near pi the antisymmetric part vanishes; take the axis from R + I.
        M = (R + np.eye(3)) / 2.0
        axis: npt.NDArray[np.float64] = M[int(np.argmax(np.diag(M)))]
        return theta * axis / float(np.linalg.norm(axis))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    out: npt.NDArray[np.float64] = theta * w / (2.0 * np.sin(theta))
    return out


def look_at(eye: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = (0.0, 0.0, 1.0)) -> Mat4:
    """`T_cam_world` of an OpenCV camera at `eye` looking at `target`, image-up towards `up`."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: view direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_world_cam = np.stack([x, y, z], axis=1)
    return invert(make_transform(R_world_cam, eye))
