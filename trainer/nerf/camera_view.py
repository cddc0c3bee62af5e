"""Render the field as a camera would see the robot alone: `render_view`."""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt
import torch

from nerfoot.geometry import Camera
from nerfoot.geometry.types import Mat4
from trainer.nerf.field import RadianceField
from trainer.nerf.render import RayBatch, render_chunked

_BOX_MARGIN_PX = 2


def _box_pixels(field: RadianceField, camera: Camera, T_cam_robot: Mat4) -> npt.NDArray[np.int64]:
    """Flat indices of the pixels whose rays can meet the field's box."""
    lo, hi = field.box_min.cpu().numpy(), field.box_max.cpu().numpy()
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.float64)
    cam = corners @ T_cam_robot[:3, :3].T + T_cam_robot[:3, 3]
    if np.any(cam[:, 2] <= 1e-6):
        return np.arange(camera.width * camera.height)
    uv = camera.project(cam)
    x0 = max(0, int(np.floor(uv[:, 0].min())) - _BOX_MARGIN_PX)
    y0 = max(0, int(np.floor(uv[:, 1].min())) - _BOX_MARGIN_PX)
    x1 = min(camera.width, int(np.ceil(uv[:, 0].max())) + 1 + _BOX_MARGIN_PX)
    y1 = min(camera.height, int(np.ceil(uv[:, 1].max())) + 1 + _BOX_MARGIN_PX)
    if x1 <= x0 or y1 <= y0:
        return np.zeros(0, np.int64)
    v, u = np.mgrid[y0:y1, x0:x1]
    out: npt.NDArray[np.int64] = (v * camera.width + u).ravel()
    return out


def render_view(
    field: RadianceField, camera: Camera, T_cam_robot: Mat4
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The robot seen by `camera` at `T_cam_robot` (robot frame): RGB (H, W, 3) on black
    and opacity (H, W), float32 in [0, 1]. Lens distortion is honoured; only the pixels
    around the field's box are marched."""
    T = np.asarray(T_cam_robot, dtype=np.float64)
    h, w = camera.height, camera.width
    rgb = np.zeros((h * w, 3), np.float32)
    alpha = np.zeros(h * w, np.float32)
    pixels = _box_pixels(field, camera, T)
    if len(pixels):
        d = camera.unproject(np.stack([pixels % w, pixels // w], axis=1).astype(np.float64))
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        T_robot_cam = np.linalg.inv(T)
        dirs = d @ T_robot_cam[:3, :3].T
        device = field.box_min.device
        dirs_t = torch.as_tensor(dirs, dtype=torch.float32, device=device)
        origins = torch.as_tensor(T_robot_cam[:3, 3], dtype=torch.float32, device=device)
        out_rgb, out_alpha = render_chunked(field, RayBatch(origins.expand_as(dirs_t), dirs_t))
        rgb[pixels] = out_rgb.clamp(0.0, 1.0).cpu().numpy()
        alpha[pixels] = out_alpha.clamp(0.0, 1.0).cpu().numpy()
    return rgb.reshape(h, w, 3), alpha.reshape(h, w)
