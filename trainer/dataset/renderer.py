"""The renderer interface the compositor draws the robot with, and crop rendering.

A renderer maps a camera and `T_cam_robot` to the robot alone: `(rgb, alpha)`, float32
arrays (H, W, 3) and (H, W) in [0, 1]. The real one is the trained field
(`trainer.dataset.nerf_renderer.NerfRenderer`);
`trainer.dataset.pybullet_renderer` is a stand-in for development and tests.
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError
from nerfoot.geometry import Camera, Pose2D
from nerfoot.geometry.types import Mat4, Points3
from nerfoot.geometry.window import prism_box

log = logging.getLogger(__name__)

RGB = npt.NDArray[np.float32]
"""(H, W, 3) float32 in [0, 1]"""
Alpha = npt.NDArray[np.float32]
"""(H, W) float32 in [0, 1]"""

_CROP_MARGIN_PX = 4


class Renderer(Protocol):
    """Renders the robot alone (on black, with its opacity) for one camera."""

    def __call__(self, camera: Camera, T_cam_robot: Mat4) -> tuple[RGB, Alpha]:
        """`(rgb, alpha)` of the robot seen by `camera` at `T_cam_robot`."""
        ...


RENDERERS = {
    "nerf": "trainer.dataset.nerf_renderer:NerfRenderer",
    "pybullet": "trainer.dataset.pybullet_renderer:PybulletRenderer",
}
"""Renderer backends by name (stage dataset's `renderer` setting), imported lazily."""


def make_renderer(name: str, work: Path) -> Renderer:
    """The renderer `name` for a work folder (its `for_work(work)` constructor)."""
    if name not in RENDERERS:
        raise InputError(f"unknown renderer {name!r}; known: {', '.join(RENDERERS)}")
    module, _, cls = RENDERERS[name].partition(":")
    renderer: Renderer = getattr(importlib.import_module(module), cls).for_work(work)
    return renderer


def image_box(
    camera: Camera, T_cam_robot: Mat4, corners: Points3, margin: int = 0
) -> tuple[int, int, int, int] | None:
    """The pixel box (x0, y0, x1, y1), exclusive end, of `corners` (robot frame) clipped to
    the image and rounded out to whole pixels; None when the box is behind the camera or
    outside the image."""
    box = prism_box(camera, T_cam_robot, corners, [Pose2D(0.0, 0.0, 0.0)])
    if box is None:
        return None
    x0 = max(0, int(np.floor(box[0])) - margin)
    y0 = max(0, int(np.floor(box[1])) - margin)
    x1 = min(camera.width, int(np.ceil(box[2])) + margin)
    y1 = min(camera.height, int(np.ceil(box[3])) + margin)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def render_cropped(
    renderer: Renderer, camera: Camera, T_cam_robot: Mat4, corners: Points3
) -> tuple[RGB, Alpha]:
    """Render only the pixels around the robot's box (a crop is a camera with a shifted
    principal point), pasted into full-size arrays: the field is costly per ray."""
    rgb = np.zeros((camera.height, camera.width, 3), np.float32)
    alpha = np.zeros((camera.height, camera.width), np.float32)
    box = image_box(camera, T_cam_robot, corners, margin=_CROP_MARGIN_PX)
    if box is None:
        return rgb, alpha
    x0, y0, x1, y1 = box
    crop = camera.crop(x0, y0, x1 - x0, y1 - y0)
    c_rgb, c_alpha = renderer(crop, T_cam_robot)
    rgb[y0:y1, x0:x1] = c_rgb
    alpha[y0:y1, x0:x1] = c_alpha
    return rgb, alpha
