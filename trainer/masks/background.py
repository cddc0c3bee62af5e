"""A background model of the static scene, from the frames where the robot is elsewhere.

The camera is static and the robot covers only its box, so the median of a pixel over the
frames whose box (grown by a margin) does not cover it is the scene without the robot.
Per-frame gains absorb global lighting changes (auto exposure, flicker) first.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

Stack = npt.NDArray[np.uint8]
"""(N, h, w, 3) frames"""
Valid = npt.NDArray[np.bool_]
"""(N, h, w) where a frame shows the background"""

_EXCLUDED = np.iinfo(np.int16).max


@dataclass(frozen=True)
class Background:
    """The scene without the robot over a region, and how each frame's lighting differs."""

    image: npt.NDArray[np.float32]
    """(h, w, 3) background colour"""
    frames_seen: npt.NDArray[np.int64]
    """(h, w) how many frames show each pixel as background (0: inpainted)"""
    gains: npt.NDArray[np.float32]
    """(N, 3) per-frame, per-channel gain: frame ≈ gain * background"""

    @property
    def seen(self) -> npt.NDArray[np.bool_]:
        """(h, w) pixels observed as background in at least one frame (others inpainted)."""
        return np.asarray(self.frames_seen > 0)

    def seen_in_under(self, fraction: float) -> npt.NDArray[np.bool_]:
        """(h, w) pixels observed as background in under `fraction` of the frames."""
        return np.asarray(self.frames_seen < fraction * len(self.gains))


def masked_median(
    stack: Stack, valid: Valid
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """Per-pixel median over the frames where `valid` holds, and how many there were.

    Hand-written rather than `np.nanmedian`: sorting int16 with excluded samples pushed to
    the end is several times faster and needs a quarter of the memory of float NaN arrays.
    """
    count = valid.sum(axis=0)
    median = np.zeros(stack.shape[1:], dtype=np.float32)
    rows = max(1, (1 << 24) // max(1, stack.shape[0] * stack.shape[2] * 3))
    for r0 in range(0, stack.shape[1], rows):
        block = stack[:, r0 : r0 + rows].astype(np.int16)
        block[~valid[:, r0 : r0 + rows]] = _EXCLUDED
        block.sort(axis=0)
        c = count[r0 : r0 + rows]
        lo = np.clip((c - 1) // 2, 0, None)[None, :, :, None]
        hi = np.clip(c // 2, 0, None)[None, :, :, None]
        lo = np.broadcast_to(lo, (1, *block.shape[1:]))
        hi = np.broadcast_to(hi, (1, *block.shape[1:]))
        m = (np.take_along_axis(block, lo, 0) + np.take_along_axis(block, hi, 0)) / 2.0
        median[r0 : r0 + rows] = m[0]
    median[count == 0] = 0.0
    return median, count


def frame_gains(
    stack: Stack, valid: Valid, reference: npt.NDArray[np.float32]
) -> npt.NDArray[np.float32]:
    """(N, 3) gains: the median ratio of each frame to `reference` over its valid pixels."""
    gains = np.ones((stack.shape[0], 3), dtype=np.float32)
    ref_ok = reference.min(axis=2) > 8.0
    for i in range(stack.shape[0]):
        sel = valid[i] & ref_ok
        if sel.sum() < 50:
            continue
        ratio = stack[i][sel].astype(np.float32) / reference[sel]
        gains[i] = np.median(ratio, axis=0)
    return gains


def estimate_background(stack: Stack, valid: Valid) -> Background:
    """The background of the region: gain-compensated masked median, holes inpainted."""
    first, count = masked_median(stack, valid)
    gains = frame_gains(stack, valid, first)
    if np.abs(gains - 1.0).max() > 0.01:
        normalized = np.clip(stack / gains[:, None, None, :], 0, 255).astype(np.uint8)
        first, count = masked_median(normalized, valid)
    seen = count > 0
    image = first
    if not seen.all():
        holes = (~seen).astype(np.uint8)
        image = cv2.inpaint(
            np.clip(first, 0, 255).astype(np.uint8), holes, 5, cv2.INPAINT_TELEA
        ).astype(np.float32)
        image[seen] = first[seen]
    return Background(image=image, frames_seen=count, gains=gains)
