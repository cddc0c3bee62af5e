"""The one place that maps between the floor (z = 0 of a floor frame) and image pixels."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.camera import Camera
from nerfoot.geometry.transforms import invert
from nerfoot.geometry.types import Array, Mat3, Mat4, Pixels, Points2, Points3


def floor_homography(K: npt.ArrayLike, T_cam_floor: Mat4) -> Mat3:
    """`H_img_floor`: floor (x, y, 1) to undistorted image pixels, `K [r1 r2 t]`, scaled."""
    T = np.asarray(T_cam_floor, dtype=np.float64)
    H = np.asarray(K, dtype=np.float64) @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    out: Mat3 = H / H[2, 2]
    return out


def floor_to_image(camera: Camera, T_cam_floor: Mat4, xy: npt.ArrayLike) -> Pixels:
    """Floor points (N, 2) to pixels of the camera image, lens distortion included."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    pts = np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=1)
    return camera.project_from(T_cam_floor, pts)


def pixel_rays(camera: Camera, T_cam_floor: Mat4, uv: npt.ArrayLike) -> tuple[Points3, Points3]:
    """Ray origins and unit directions (N, 3), in the floor frame, through pixels `uv`."""
    dirs_cam = camera.unproject(uv)
    T_floor_cam = invert(T_cam_floor)
    dirs = dirs_cam @ T_floor_cam[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.broadcast_to(T_floor_cam[:3, 3], dirs.shape).copy()
    return origins, dirs


def rays_hit_floor(origins: Points3, dirs: Points3, height: float = 0.0) -> Points3:
    """Where rays meet the plane z = `height`; NaN where they never do (parallel or away)."""
    oz, dz = origins[:, 2], dirs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (height - oz) / dz
    s[~(s > 0)] = np.nan
    out: Points3 = origins + s[:, None] * dirs
    return out


def image_to_floor(camera: Camera, T_cam_floor: Mat4, uv: npt.ArrayLike) -> Points2:
    """Pixels (N, 2) to floor points (N, 2); NaN for pixels above the horizon."""
    origins, dirs = pixel_rays(camera, T_cam_floor, uv)
    hits: Points2 = rays_hit_floor(origins, dirs)[:, :2]
    return hits


def camera_yaw_on_floor(T_cam_floor: Mat4) -> float:
    """Angle (radians, CCW from floor x) of the camera's forward axis projected on the floor."""
    forward = invert(T_cam_floor)[:3, 2]
    return float(np.arctan2(forward[1], forward[0]))


def heading_in_camera(T_cam_floor: Mat4, yaw: float) -> float:
    """SPEC's heading: the robot's floor yaw measured from the camera's forward direction
    projected on the floor, counter-clockwise, wrapped to (-pi, pi]."""
    rel = yaw - camera_yaw_on_floor(T_cam_floor)
    return float(np.arctan2(np.sin(rel), np.cos(rel)))


_STEP_M = 1e-3
"""Floor step of the finite differences in `floor_metres_per_pixel` (the map is smooth)."""


def floor_metres_per_pixel(camera: Camera, T_cam_floor: Mat4, xy: npt.ArrayLike) -> Array:
    """(N,) the most floor one image pixel spans at each floor point: the largest stretch of
    the image-to-floor map there (along the viewing ray, where the floor is foreshortened).
    An error of e pixels in the image is at most e times this on the floor. NaN where the
    point is not in front of the camera."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    here = floor_to_image(camera, T_cam_floor, xy)
    du = (floor_to_image(camera, T_cam_floor, xy + np.array([_STEP_M, 0.0])) - here) / _STEP_M
    dv = (floor_to_image(camera, T_cam_floor, xy + np.array([0.0, _STEP_M])) - here) / _STEP_M
    # the smallest singular value of each 2x2 Jacobian [du dv] (pixels per metre), in
    # closed form: s^2 = (|J|^2 - sqrt(|J|^4 - 4 det^2)) / 2 (|J| the Frobenius norm)
    frobenius = (du**2).sum(axis=1) + (dv**2).sum(axis=1)
    det = du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        low = 0.5 * (frobenius - np.sqrt(np.maximum(frobenius**2 - 4.0 * det**2, 0.0)))
        out: Array = np.where(low > 0.0, 1.0 / np.sqrt(low), np.nan)
    return out
