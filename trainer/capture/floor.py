"""The robot's pixels in each frame, against the floor behind it.

Why not the subtractor's foreground alone: a mixture model (MOG2, KNN) learned over a
spin clip takes the robot's colours for background wherever the robot covers a pixel in
many frames (the inner part of the swept ring, the core it never leaves), so it sees only
the robot's sweeping rim (14 % of the robot's pixels on a 320x240 Husky clip). OpenCV has
no background model that leaves out given pixels in given frames, so the floor is
estimated by the masked median the masks stage uses (`trainer.masks.background`), over
the frames where the robot is elsewhere: first outside the subtractor's rough boxes,
grown, then outside the previous pass's silhouettes. Where the floor is rarely seen the
median is replaced by OpenCV's inpainting of the floor around it, and a pixel there is
the robot's when its colour is not the floor's in any light (its chromaticity differs),
since the inpainted floor's brightness is a guess.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import disk
from trainer.capture.options import BoxesOptions
from trainer.capture.zone import SpinZone, hull
from trainer.masks.background import Background, estimate_background
from trainer.masks.shadows import ShadowModel, evidence, noise_level

log = logging.getLogger(__name__)

Mask = npt.NDArray[np.bool_]
Masks = npt.NDArray[np.bool_]
Stack = npt.NDArray[np.uint8]

SHADOW = ShadowModel()
"""A cast shadow: the floor darkened to 55-92 %, its chromaticity kept (the masks stage's
strict test)."""
INPAINT_RADIUS_PX = 3
"""OpenCV inpainting's neighbourhood; the holes are filled from their rim inwards anyway."""


def keep_touching(mask: Mask, anchor: Mask) -> Mask:
    """The 8-connected regions of `mask` that overlap `anchor`."""
    count, found = cv2.connectedComponents(mask.astype(np.uint8))
    if count < 2:
        return np.zeros(mask.shape, bool)
    labels = np.asarray(found, dtype=np.int64)
    hit = np.zeros(count, bool)
    hit[np.unique(labels[anchor & mask])] = True
    hit[0] = False
    return np.asarray(hit[labels])


def _rect(mask: Mask, margin: int) -> Mask:
    """The bounding rectangle of `mask` grown by `margin` pixels, as a mask."""
    out = np.zeros(mask.shape, bool)
    ys, xs = np.nonzero(mask)
    if len(xs):
        out[
            max(ys.min() - margin, 0) : ys.max() + margin + 1,
            max(xs.min() - margin, 0) : xs.max() + margin + 1,
        ] = True
    return out


def _floor_image(bg: Background, rarely_seen: float) -> tuple[npt.NDArray[np.float32], Mask]:
    """The floor colour per pixel (inpainted where rarely seen) and where it is inpainted."""
    rare = bg.seen_in_under(rarely_seen)
    if not rare.any():
        return bg.image, rare
    painted = cv2.inpaint(
        np.clip(bg.image + 0.5, 0, 255).astype(np.uint8),
        rare.astype(np.uint8),
        INPAINT_RADIUS_PX,
        cv2.INPAINT_TELEA,
    ).astype(np.float32)
    painted[~rare] = bg.image[~rare]
    return painted, rare


def _silhouettes(
    stack: Stack,
    exclusion: Masks,
    anchors: Masks,
    near: Mask,
    opts: BoxesOptions,
) -> Masks:
    """One pass: the floor outside `exclusion`, then each frame's robot against it."""
    bg = estimate_background(stack, ~exclusion)
    floor, rare = _floor_image(bg, opts.rarely_seen)
    floorlike = ShadowModel(
        ratio_min=opts.floor_ratio,
        ratio_max=1.0 / opts.floor_ratio,
        chroma_tol=opts.floor_chroma_tol,
    )
    out = np.zeros(stack.shape[:3], bool)
    speck = disk(1)
    for i, frame in enumerate(stack):
        f = frame.astype(np.float32) / bg.gains[i]
        noise = noise_level(f, floor, ~exclusion[i] & ~rare)
        diff, (shadow, floor_any_light) = evidence(f, floor, noise, [SHADOW, floorlike])
        robot = (diff > opts.threshold) & np.where(rare, ~floor_any_light, ~shadow) & near
        robot = cv2.morphologyEx(robot.astype(np.uint8), cv2.MORPH_OPEN, speck) > 0
        out[i] = keep_touching(robot, anchors[i])
    return out


def robot_masks(
    stack: Stack,
    moving: Masks,
    zone: SpinZone,
    anchors: Sequence[Mask],
    opts: BoxesOptions,
) -> Masks:
    """(N, H, W) the robot's pixels per frame (empty where none are found).

    `anchors[i]` marks where the robot is in frame i (the spin zone, or a tracker's box):
    the blobs overlapping it are the robot's.
    """
    size = zone.size_px
    near_full = cv2.dilate(zone.mask.astype(np.uint8), disk(round(opts.near_frac * size))) > 0
    ys, xs = np.nonzero(near_full)
    rows, cols = slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1)
    crop = stack[:, rows, cols]
    near = near_full[rows, cols]
    anchor = np.stack([a[rows, cols] for a in anchors])
    core = zone.mask[rows, cols] & ~moving[:, rows, cols].any(axis=0)
    first = round(opts.first_margin_frac * size)
    exclusion = np.stack(
        [
            _rect(keep_touching(m & near, a) | core, first)
            for m, a in zip(moving[:, rows, cols], anchor, strict=True)
        ]
    )
    grow = disk(max(1, round(opts.margin_frac * size)))
    masks = np.zeros(crop.shape[:3], bool)
    for _ in range(opts.passes + 1):
        masks = _silhouettes(crop, exclusion, anchor, near, opts)
        for i, m in enumerate(masks):
            if m.any():
                exclusion[i] = cv2.dilate(hull(m).astype(np.uint8), grow) > 0
    out = np.zeros(stack.shape[:3], bool)
    out[:, rows, cols] = masks
    log.debug("robot found in %d of %d frames", int(masks.any(axis=(1, 2)).sum()), len(masks))
    return out
