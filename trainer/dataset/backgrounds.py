"""Backgrounds to composite the robot over: the capture's plate and procedural scenes.

Nothing is downloaded: besides the capture's own static scene (the background plate),
backgrounds are procedural floors (tiles, planks, speckle, concrete) warped onto the
camera's floor through its homography, with a wall above the horizon, or flat textures.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, disk, floor_homography, image_to_floor
from nerfoot.geometry.types import Mat4
from trainer.masks.background import estimate_background

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]
"""(H, W, 3) uint8 RGB"""

_TEXTURE_PX_PER_M = 100


def background_plate(
    frames: Iterable[tuple[Image, npt.NDArray[np.uint8]]], width: int, height: int
) -> Image:
    """The static scene without the robot at `width` x `height`: the masks stage's
    background model over the frames (resized), inpainted wherever the robot ever stood
    or cast its shadow: the union of all its masks, grown by a quarter of its size (the
    robot spins in place, so its shadow is in every frame and a median would keep it)."""
    stack, union = [], np.zeros((height, width), np.uint8)
    for img, mask in frames:
        stack.append(cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA))
        m = cv2.resize(mask, (width, height), interpolation=cv2.INTER_NEAREST)
        union |= (m > 0).astype(np.uint8)
    if not stack:
        raise ValueError("no frames for the background plate")
    ys, xs = np.nonzero(union)
    grow = int(0.25 * max(np.ptp(xs), np.ptp(ys))) if len(xs) else 0
    hidden = cv2.dilate(union, disk(grow)) > 0
    valid = np.broadcast_to(~hidden, (len(stack), height, width))
    bg = estimate_background(np.stack(stack), np.ascontiguousarray(valid))
    log.info(
        "background plate from %d frames, %.1f %% inpainted", len(stack), 100 * (1 - bg.seen.mean())
    )
    return np.clip(bg.image, 0, 255).astype(np.uint8)


def _noise(rng: np.random.Generator, size: int, scale: int) -> npt.NDArray[np.float32]:
    """Smooth value noise in [0, 1]: random values upsampled with bicubic interpolation."""
    n = max(2, size // max(1, scale))
    base = rng.random((n, n)).astype(np.float32)
    return np.clip(cv2.resize(base, (size, size), interpolation=cv2.INTER_CUBIC), 0, 1)


def _colour(rng: np.random.Generator) -> npt.NDArray[np.float32]:
    return rng.uniform(20, 235, size=3).astype(np.float32)


def texture(rng: np.random.Generator, size: int) -> Image:
    """One procedural square texture: tiles, planks, speckle, concrete or stripes."""
    kind = rng.integers(5)
    a, b = _colour(rng), _colour(rng)
    if kind == 0:  # tiles with grout lines
        tile = int(rng.integers(size // 12, size // 3))
        yy, xx = np.mgrid[0:size, 0:size]
        checker = ((xx // tile + yy // tile) % 2).astype(np.float32)
        grout = ((xx % tile) < 2) | ((yy % tile) < 2)
        t = a[None, None] * (1 - checker[..., None] * 0.3) + 0.0
        t[grout] = b
    elif kind == 1:  # wooden planks
        plank = int(rng.integers(size // 16, size // 6))
        yy, xx = np.mgrid[0:size, 0:size]
        row = yy // plank
        grain = _noise(rng, size, 4)[..., None]
        shade = (0.75 + 0.25 * ((row * 7919) % 13) / 12.0)[..., None]
        t = a[None, None] * shade * (0.8 + 0.2 * grain)
        t[(yy % plank) < 2] = b * 0.5
    elif kind == 2:  # speckle (terrazzo, carpet)
        t = a[None, None] * (0.7 + 0.3 * _noise(rng, size, 2)[..., None])
        dots = rng.random((size, size)) < 0.02
        t[dots] = b
    elif kind == 3:  # concrete: multi-scale noise
        n = 0.5 * _noise(rng, size, 64) + 0.3 * _noise(rng, size, 16) + 0.2 * _noise(rng, size, 4)
        t = a[None, None] * (0.6 + 0.4 * n[..., None]) + b[None, None] * 0.1 * n[..., None]
    else:  # stripes at an angle
        yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
        ang = rng.uniform(0, np.pi)
        period = rng.uniform(8, size / 4)
        s = (np.sin((xx * np.cos(ang) + yy * np.sin(ang)) * 2 * np.pi / period) > 0)[..., None]
        t = np.where(s, a[None, None], b[None, None])
    out: Image = np.clip(t, 0, 255).astype(np.uint8)
    return out


class TextureBank:
    """A fixed set of procedural textures, made once and reused with random flips and
    rotations (making one costs ~10 ms, far more than compositing a sample)."""

    def __init__(self, rng: np.random.Generator, count: int = 48, size: int = 512) -> None:
        self._textures = [texture(rng, size) for _ in range(count)]

    def pick(self, rng: np.random.Generator) -> Image:
        """A random texture, randomly flipped and rotated by a multiple of 90 degrees."""
        t = self._textures[int(rng.integers(len(self._textures)))]
        t = np.rot90(t, int(rng.integers(4)))
        return np.ascontiguousarray(t[:, ::-1] if rng.random() < 0.5 else t)


def procedural_scene(
    rng: np.random.Generator,
    bank: TextureBank,
    camera: Camera,
    T_cam_floor: Mat4,
    extent_m: float = 12.0,
) -> Image:
    """A floor texture seen through the camera (warped by its floor homography, lens
    distortion ignored) under a textured wall; the wall only when the floor is not seen."""
    w, h = camera.width, camera.height
    wall = cv2.resize(bank.pick(rng), (w, h), interpolation=cv2.INTER_LINEAR)
    floor_tex = bank.pick(rng)
    size = floor_tex.shape[0]
    px_per_m = size / extent_m * rng.uniform(0.5, 2.0)
    # floor (x, y) metres -> texture pixels, centred on a random offset
    ox, oy = rng.uniform(-extent_m / 4, extent_m / 4, size=2)
    S = np.array(
        [
            [px_per_m, 0, size / 2 - ox * px_per_m],
            [0, px_per_m, size / 2 - oy * px_per_m],
            [0, 0, 1],
        ]
    )
    H = floor_homography(camera.K, T_cam_floor) @ np.linalg.inv(S)
    floor = cv2.warpPerspective(
        floor_tex, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )
    # pixels whose ray meets the floor near the texture's centre get the floor, others the
    # wall; decided on a coarse grid (the boundary is smooth) and resized
    step = 4
    vv, uu = np.mgrid[0:h:step, 0:w:step]
    xy = image_to_floor(camera, T_cam_floor, np.stack([uu.ravel(), vv.ravel()], axis=1))
    with np.errstate(invalid="ignore"):
        dist = np.linalg.norm(xy - np.array([ox, oy]), axis=1)
        near = (dist < extent_m * rng.uniform(0.3, 0.6)).astype(np.uint8).reshape(vv.shape)
    is_floor = cv2.resize(near, (w, h), interpolation=cv2.INTER_NEAREST) > 0
    if not is_floor.any():
        return np.asarray(wall, np.uint8)
    scene: Image = np.where(is_floor[..., None], floor, wall).astype(np.uint8)
    return scene
