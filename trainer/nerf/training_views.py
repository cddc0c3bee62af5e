"""The training input of the field: posed, masked views of one camera, and their rays."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from nerfoot.geometry import Camera
from trainer.masks.thin_parts import SMALL_ROBOT_PX, robot_size_px
from trainer.nerf.metrics import mask_box
from trainer.nerf.plane import Poses
from trainer.nerf.render import RayBatch

RAY_MARGIN_PX = 12
"""Rays are drawn from each mask's box grown by this much (the rest is background anyway)."""


@dataclass
class Views:
    """Frames of a capture with their masks and camera poses (T_cam_robot, robot frame)."""

    camera: Camera
    frames: list[int]
    images: npt.NDArray[np.uint8]
    """(N, H, W, 3) RGB"""
    masks: npt.NDArray[np.bool_]
    """(N, H, W)"""
    poses: Poses

    def __post_init__(self) -> None:
        n = len(self.frames)
        if not (len(self.images) == len(self.masks) == len(self.poses) == n) or n == 0:
            raise ValueError("views need as many images, masks and poses as frames (and some)")

    def subset(self, index: npt.NDArray[np.int64]) -> Views:
        """The views at positions `index`."""
        return Views(
            self.camera,
            [self.frames[i] for i in index],
            self.images[index],
            self.masks[index],
            self.poses[index],
        )


def camera_dirs(camera: Camera) -> Tensor:
    """Unit ray directions (H*W, 3) in the camera frame for every pixel, distortion included."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    d = camera.unproject(np.stack([u.ravel(), v.ravel()], axis=1))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return torch.as_tensor(d, dtype=torch.float32)


@dataclass
class RayPool:
    """Every training ray: its view and flat pixel index, with colour and mask target."""

    view: Tensor
    pixel: Tensor
    rgb: Tensor
    """(R, 3) float in [0, 1]"""
    inside: Tensor
    """(R,) float, 1 where the mask says robot"""
    ring: Tensor
    """(R,) bool, True in the ring just outside a mask whose label is not trusted"""


def pool_rays(R: Tensor, t: Tensor, pool: RayPool, dirs: Tensor, idx: Tensor) -> RayBatch:
    """Rays in the robot frame of the pool's rays `idx`, from the views' camera rotations
    R (V, 3, 3) and centres t (V, 3) in the robot frame (a pose model's output).

    Gathered by `index_select`, whose backward sums each view's rays in order: advanced
    indexing's adds them with CPU atomics on 2 threads, in the last bits different from
    run to run."""
    view = pool.view[idx]
    d = (R.index_select(0, view) @ dirs[pool.pixel[idx]][:, :, None]).squeeze(-1)
    return RayBatch(t.index_select(0, view), d)


def edge_ring_px(masks: npt.NDArray[np.bool_], setting: int = -1) -> int:
    """The width of the untrusted ring outside the masks (`NerfSettings.mask_band_px`):
    `setting` when given (>= 0), else 1 px for a small robot (median mask box under
    `SMALL_ROBOT_PX`) and 0 up close.

    Far away the masks miss 1-2 px bars of bumper and tyre rim just outside their edge;
    unlabelled, that ring keeps them from carving the robot and pulling the poses (the far
    camera's tilt within 0.5 deg on three seeds; docs/lab/2026-12-24-poses-sessions.md, "the
    ring trains unlabelled"). Up close the ring is the base's shadow, which the field must
    see as floor, the same split as the masks' own repairs (`trainer.masks.thin_parts`).
    """
    if setting >= 0:
        return setting
    boxes = np.array([b for b in (mask_box(m, margin=0) for m in masks) if b is not None])
    return 1 if len(boxes) and robot_size_px(boxes.astype(np.float64)) < SMALL_ROBOT_PX else 0


def ray_pool(views: Views, device: torch.device, band_px: int = 0) -> RayPool:
    """Rays of all views from the pixels around each mask's box; those in the `band_px`-wide
    ring just outside each mask are flagged (`RayPool.ring`, `NerfSettings.mask_band_px`)."""
    if band_px < 0:
        raise ValueError(f"the ring's width must be resolved (edge_ring_px), not {band_px}")
    h, w = views.camera.height, views.camera.width
    view_ids, pixels, rings = [], [], []
    ring_kernel = np.ones((2 * band_px + 1, 2 * band_px + 1), np.uint8)
    for i, mask in enumerate(views.masks):
        box = mask_box(mask, RAY_MARGIN_PX)
        if box is None:
            continue
        x0, y0, x1, y1 = box
        vv, uu = np.mgrid[y0:y1, x0:x1]
        ring = np.zeros(vv.shape, bool)
        if band_px > 0:
            near = cv2.dilate(mask.astype(np.uint8), ring_kernel)[y0:y1, x0:x1] > 0
            ring = near & ~mask[y0:y1, x0:x1]
        pixels.append((vv * w + uu).ravel())
        rings.append(ring.ravel())
        view_ids.append(np.full(vv.size, i))
    if not pixels:
        raise ValueError("no view has a mask to train on")
    view = np.concatenate(view_ids)
    pixel = np.concatenate(pixels)
    flat_images = views.images.reshape(len(views.frames), h * w, 3)
    rgb = flat_images[view, pixel].astype(np.float32) / 255.0
    inside = views.masks.reshape(len(views.frames), h * w)[view, pixel].astype(np.float32)
    return RayPool(
        torch.as_tensor(view, device=device),
        torch.as_tensor(pixel, device=device),
        torch.as_tensor(rgb, device=device),
        torch.as_tensor(inside, device=device),
        torch.as_tensor(np.concatenate(rings), device=device),
    )
