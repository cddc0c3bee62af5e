"""The weight-free backend: background difference, shadow suppression, box-seeded GrabCut."""

from __future__ import annotations

from typing import ClassVar

import cv2
import numpy as np
import numpy.typing as npt

from trainer.masks.backends import MaskBackend
from trainer.masks.background import estimate_background
from trainer.masks.boxes import box_masks, roi_of
from trainer.masks.shadows import ShadowModel, evidence, noise_level
from trainer.pipeline.stage import Progress


class ClassicBackend(MaskBackend):
    """Background model + difference, seeded by box-limited GrabCut, in two or more passes.

    Pass one builds the background from pixels outside each frame's grown box; pixels the
    box always covers are unseen there (inpainted), so its masks come from box-seeded
    GrabCut, which copes with that rough background. Later passes rebuild the background
    from the pixels outside each frame's previous mask (grown by a few pixels), which sees
    the floor between and beside the robot as it spins, and then a plain thresholded
    difference is the sharper mask: on simulated captures it beat GrabCut on the final
    pass by 0.04 IoU, GrabCut's smoothness pulling the boundary inside by about a pixel.
    """

    name: ClassVar[str] = "classic"

    def __init__(
        self,
        *,
        box_margin_px: float = 6.0,
        box_margin_frac: float = 0.06,
        seed_threshold: float = 6.0,
        threshold: float = 10.0,
        grabcut_iters: int = 3,
        passes: int = 2,
        exclude_px: int = 7,
        max_hole_px: int = 30,
    ) -> None:
        self.box_margin_px = box_margin_px
        self.box_margin_frac = box_margin_frac
        self.seed_threshold = seed_threshold
        self.threshold = threshold
        self.grabcut_iters = grabcut_iters
        self.passes = max(2, passes)
        self.exclude_px = exclude_px
        self.max_hole_px = max_hole_px
        self.shadows = ShadowModel()

    def segment(
        self,
        frames: npt.NDArray[np.uint8],
        boxes: npt.NDArray[np.float64],
        progress: Progress,
    ) -> npt.NDArray[np.bool_]:
        """(N, H, W) masks; the work happens in the region around all boxes."""
        n, height, width = frames.shape[:3]
        size = float(np.median(np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])))
        margin = self.box_margin_px + self.box_margin_frac * size
        roi = roi_of(boxes, 2.0 * margin + 4.0, width, height)
        x0, y0, x1, y1 = roi
        stack = frames[:, y0:y1, x0:x1]
        in_box = box_masks(boxes, margin, roi)
        valid = ~box_masks(boxes, 2.0 * margin, roi)
        masks = np.zeros((n, y1 - y0, x1 - x0), dtype=bool)
        grow = _disk(self.exclude_px)
        for p in range(self.passes):
            background = estimate_background(stack, valid)
            desc = f"pass {p + 1}/{self.passes}"
            for i in progress.track(range(n), total=n, description=desc):
                frame = stack[i].astype(np.float32) / background.gains[i]
                if p == 0:
                    masks[i] = self._seed(frame, background.image, in_box[i], valid[i])
                else:
                    masks[i] = self._difference(frame, background.image, in_box[i], valid[i])
            valid = ~np.stack([cv2.dilate(m.astype(np.uint8), grow) > 0 for m in masks])
        out = np.zeros((n, height, width), dtype=bool)
        out[:, y0:y1, x0:x1] = masks
        return out

    def _evidence(
        self,
        frame: npt.NDArray[np.float32],
        background: npt.NDArray[np.float32],
        outside: npt.NDArray[np.bool_],
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
        noise = noise_level(frame, background, outside)
        return evidence(frame, background, noise, self.shadows)

    def _difference(
        self,
        frame: npt.NDArray[np.float32],
        background: npt.NDArray[np.float32],
        in_box: npt.NDArray[np.bool_],
        outside: npt.NDArray[np.bool_],
    ) -> npt.NDArray[np.bool_]:
        diff, shadow = self._evidence(frame, background, outside)
        return _clean((diff > self.threshold) & ~shadow & in_box, self.max_hole_px)

    def _seed(
        self,
        frame: npt.NDArray[np.float32],
        background: npt.NDArray[np.float32],
        in_box: npt.NDArray[np.bool_],
        outside: npt.NDArray[np.bool_],
    ) -> npt.NDArray[np.bool_]:
        """A rough mask with a rough background: difference seeds, GrabCut in the box."""
        diff, shadow = self._evidence(frame, background, outside)
        fg = (diff > self.seed_threshold) & ~shadow & in_box
        fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, _disk(1)) > 0
        if fg.sum() < 30 or self.grabcut_iters <= 0:
            return _clean(fg, self.max_hole_px)
        sure = cv2.erode(((diff > 2.5 * self.seed_threshold) & fg).astype(np.uint8), _disk(2)) > 0
        gc = np.full(fg.shape, cv2.GC_PR_BGD, dtype=np.uint8)
        gc[fg] = cv2.GC_PR_FGD
        gc[sure] = cv2.GC_FGD
        gc[~in_box] = cv2.GC_BGD
        gc[shadow & ~sure] = cv2.GC_BGD
        image = np.clip(frame, 0, 255).astype(np.uint8)
        bgd = np.zeros((1, 65), np.float64)
        fgd = np.zeros((1, 65), np.float64)
        mode = cv2.GC_INIT_WITH_MASK
        cv2.grabCut(image, gc, (0, 0, 0, 0), bgd, fgd, self.grabcut_iters, mode)
        return _clean((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD), self.max_hole_px)


def _disk(radius: int) -> npt.NDArray[np.uint8]:
    size = (2 * radius + 1, 2 * radius + 1)
    return np.asarray(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, size), dtype=np.uint8)


def _clean(mask: npt.NDArray[np.bool_], max_hole_px: int) -> npt.NDArray[np.bool_]:
    """Drop specks (blobs under a tenth of the largest) and fill holes of a few pixels.

    Larger holes are kept: a robot's silhouette has real ones (between wheels and body).
    """
    m = mask.astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if count <= 1:
        return mask
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero(areas >= 0.1 * areas.max()) + 1
    out = np.isin(labels, keep)
    holes = (~out).astype(np.uint8)
    _, hlabels, hstats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    small = np.flatnonzero(hstats[1:, cv2.CC_STAT_AREA] <= max_hole_px) + 1
    if len(small):
        out |= np.isin(hlabels, small)
    return out
