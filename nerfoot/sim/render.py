"""Pybullet's CPU renderer driven by our camera model (K, T_cam_world), not by OpenGL matrices.

The conversion is the one place that knows both conventions: OpenCV camera frame (x right,
y down, z forward; pixel centre (0, 0) at (0, 0)) and OpenGL's (x right, y up, z backward;
pixel centres at half-integers of normalised device coordinates).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera
from nerfoot.geometry.types import Mat4
from nerfoot.sim.bullet import p

log = logging.getLogger(__name__)

NEAR_M = 0.05
FAR_M = 40.0
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
# Where the tiny renderer samples pixel (i, j), in OpenCV pixels: at (i, j + 1) (it samples
# integer OpenGL coordinates and flips the rows). Measured by rendering random flat boxes and
# comparing the silhouettes' centroids with our projection (tests/sim/test_robots_render):
# the mean offset is < 0.05 px; single shapes scatter by ~0.2 px (its vertices snap to pixels).
_SAMPLE_OFFSET_U = 0.0
_SAMPLE_OFFSET_V = 1.0


@dataclass(frozen=True)
class Light:
    """Light for one render: direction towards the light (world), colour and shading mix."""

    direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.5
    specular: float = 0.05
    gain: float = 1.0
    """Overall brightness applied to the finished image (flicker, exposure changes)."""


@dataclass(frozen=True)
class Frame:
    """One rendered view: BGR image, segmentation (body id per pixel, -1 none), depth buffer.

    `depth` is the renderer's non-linear buffer (0 near .. 1 far): comparable between
    renders with the same near/far planes, which is all compositing needs.
    """

    bgr: npt.NDArray[np.uint8]
    segmentation: npt.NDArray[np.int32]
    depth: npt.NDArray[np.float32]
    hidden: npt.NDArray[np.bool_] | None = None
    """Robot pixels a walker hides (`SimWorld.render_frame`); None where none was drawn."""


def view_matrix(T_cam_world: Mat4) -> list[float]:
    """Pybullet's (column-major OpenGL) view matrix of an OpenCV camera pose."""
    T_gl_world = _CV_TO_GL @ np.asarray(T_cam_world, dtype=np.float64)
    return [float(x) for x in T_gl_world.T.ravel()]


def projection_matrix(camera: Camera, near: float = NEAR_M, far: float = FAR_M) -> list[float]:
    """Pybullet's projection matrix for the pinhole part of `camera` (distortion ignored).

    A point at OpenCV pixel (u, v) lands where the renderer samples pixel (u, v), so
    principal points off the centre are honoured and masks line up with `Camera.project`.
    """
    W, H = camera.width, camera.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * camera.fx / W
    P[0, 2] = 1.0 - 2.0 * (camera.cx + _SAMPLE_OFFSET_U) / W
    P[1, 1] = 2.0 * camera.fy / H
    P[1, 2] = 2.0 * (camera.cy + _SAMPLE_OFFSET_V) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return [float(x) for x in P.T.ravel()]


def render(
    client: int,
    camera: Camera,
    T_cam_world: Mat4,
    light: Light,
    *,
    near: float = NEAR_M,
    far: float = FAR_M,
) -> Frame:
    """Render the pinhole view of `camera` at `T_cam_world` with the tiny (CPU) renderer."""
    _, _, rgba, depth, seg = p.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=view_matrix(T_cam_world),
        projectionMatrix=projection_matrix(camera, near, far),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        lightDirection=list(light.direction),
        lightColor=list(light.color),
        lightAmbientCoeff=light.ambient,
        lightDiffuseCoeff=light.diffuse,
        lightSpecularCoeff=light.specular,
        physicsClientId=client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[:, :, :3]
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    segmentation = np.asarray(seg, dtype=np.int32).reshape(camera.height, camera.width)
    depth_buffer = np.asarray(depth, dtype=np.float32).reshape(camera.height, camera.width)
    return Frame(bgr=bgr, segmentation=segmentation, depth=depth_buffer)
