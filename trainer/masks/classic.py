"""The weight-free backend: background difference, shadow suppression, box-seeded GrabCut."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from functools import partial
from typing import ClassVar

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.geometry import disk
from trainer.masks.backends import MaskBackend
from trainer.masks.background import Background, estimate_background
from trainer.masks.boxes import box_masks, roi_of
from trainer.masks.edges import refine_edges
from trainer.masks.shadows import (
    ShadowModel,
    chroma_differs,
    evidence,
    noise_level,
)
from trainer.masks.thin_parts import (
    SMALL_ROBOT_PX,
    fill_unseen_holes,
    recover_thin_parts,
    robot_size_px,
)
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Progress
from trainer.pipeline.threads import cpu_threads

Mask = npt.NDArray[np.bool_]
Floats = npt.NDArray[np.float32]

CAST_SHADOWS = ShadowModel(ratio_min=0.45, ratio_max=1.9, chroma_tol=0.04)
"""The loose shadow test of the final pass: darker *or brighter* than the background (a
pixel in the robot's shadow in most frames has a shadowed median), chroma within 0.04."""
UNSEEN_CHROMA_TOL = 0.06
"""Where the floor is rarely seen (`RARELY_SEEN`: under and beside the robot's near side
as it spins), a pixel whose chromaticity is this far from the first pass's floor is robot.
The later passes inpaint never-seen pixels from the ring around them, and take the median
of the few frames that saw the others, both darkened by the robot's shadow in most
frames; a dark grey wheel did not differ enough from that (cam2 seeds 5, 8 and 9: mask
IoU 0.85-0.91). Chromaticity holds in shadow; the first pass's floor is inpainted from
beyond the grown boxes, where neither the robot nor a missed part of it is. The pixels are
added before the edges are re-decided, so a rim of blended colour at the silhouette's edge
is judged like the rest of the edge (docs/lab/2026-12-24-poses-sessions.md, "the masks
where the floor is rarely seen")."""
RARELY_SEEN = 1 / 3
"""The share of frames under which a pixel's floor counts as rarely seen, for a robot of
any size: with never-seen pixels only, cam2 seed 9's mean mask IoU was 0.943 against 0.965
at 30 %, and on 19 cam1 captures the rule took the lowest frame from 0.864-0.961 to
0.945-0.960 (docs/lab/2026-12-24-poses-sessions.md, "the masks where the floor is rarely
seen" and "seed 14's masks")."""
UNSEEN_SHADOW_RATIO = 0.3
"""Where no frame saw the floor, both shadow tests reach down to this share of the
background's brightness (elsewhere 0.55 and 0.45). The background there is inpainted from
the ring around, lit or shadowed: its brightness is a guess, its chromaticity the floor's,
and a never-seen cast shadow at 0.47 of the lit floor was taken for robot. On 38 captures
it took those false pixels from 0.16 % to 0.05 % of the robot's area
(docs/lab/2026-12-24-poses-sessions.md, "seed 14's masks")."""


class ClassicOptions(Settings):
    """The classic backend's options (stage masks' `classic`)."""

    box_margin_px: float = Field(
        default=6.0, description="Pixels each box grows by, besides `box_margin_frac`."
    )
    box_margin_frac: float = Field(
        default=0.06, description="Fraction of the robot's size (its median box) boxes grow by."
    )
    seed_threshold: float = Field(
        default=6.0,
        description="Colour difference (in noise levels) that seeds the first pass's GrabCut.",
    )
    threshold: float = Field(
        default=10.0, description="Colour difference (in noise levels) that is robot later on."
    )
    grabcut_iters: int = Field(
        default=3, description="GrabCut iterations per frame (0: the difference alone)."
    )
    passes: int = Field(
        default=2,
        description="Passes, each with the background rebuilt around the last masks (2 or more).",
    )
    exclude_px: int = Field(
        default=7, description="Pixels a mask grows by to keep it out of the next background."
    )
    max_hole_px: int = Field(
        default=30, description="Holes in a mask up to this many pixels are filled."
    )
    thin_parts: bool | None = Field(
        default=None,
        description="Give the robot back its 1-2 px parts (None: for a small robot in view).",
    )


class ClassicBackend(MaskBackend):
    """Background model + difference, seeded by box-limited GrabCut, in two or more passes.

    Pass one builds the background from pixels outside each frame's grown box; pixels the
    box always covers are unseen there (inpainted), so its masks come from box-seeded
    GrabCut, which copes with that rough background. Later passes rebuild the background
    from the pixels outside each frame's previous mask (grown by a few pixels), which sees
    the floor between and beside the robot as it spins; there the thresholded difference
    is the mask, cast shadows cut away by a shadow-seeded GrabCut (`_difference`), and
    the edge pixels re-decided by their colour blend (`edges.refine_edges`: the threshold
    alone grew high-contrast edges by about a pixel). On simulated Husky captures (cam1)
    that took the masks from 0.90-0.94 to 0.96-0.97 IoU.

    `thin_parts` (None: when the median box is under `SMALL_ROBOT_PX`) gives a far
    camera's robot back its 1-2 px parts (`trainer.masks.thin_parts`).
    """

    name: ClassVar[str] = "classic"

    def __init__(self, options: ClassicOptions | None = None) -> None:
        self.options = ClassicOptions() if options is None else options
        self.passes = max(2, self.options.passes)
        self.shadows = ShadowModel()
        self.cast_shadows = CAST_SHADOWS
        self.unseen_shadows = replace(self.shadows, ratio_min=UNSEEN_SHADOW_RATIO)
        self.unseen_cast_shadows = replace(self.cast_shadows, ratio_min=UNSEEN_SHADOW_RATIO)

    def segment(
        self,
        frames: npt.NDArray[np.uint8],
        boxes: npt.NDArray[np.float64],
        progress: Progress,
    ) -> npt.NDArray[np.bool_]:
        """(N, H, W) masks; the work happens in the region around all boxes."""
        n, height, width = frames.shape[:3]
        size = robot_size_px(boxes)
        margin = self.options.box_margin_px + self.options.box_margin_frac * size
        roi = roi_of(boxes, 2.0 * margin + 4.0, width, height)
        x0, y0, x1, y1 = roi
        stack = frames[:, y0:y1, x0:x1]
        in_box = box_masks(boxes, margin, roi)
        valid = ~box_masks(boxes, 2.0 * margin, roi)
        masks = np.zeros((n, y1 - y0, x1 - x0), dtype=bool)
        grow = disk(self.options.exclude_px)
        thin = (
            self.options.thin_parts
            if self.options.thin_parts is not None
            else size < SMALL_ROBOT_PX
        )
        floor = None
        # Frames are independent within a pass, and OpenCV and NumPy release the GIL:
        # threads share the cores without copying the stack to processes.
        with ThreadPoolExecutor(cpu_threads()) as pool:
            for p in range(self.passes):
                background = estimate_background(stack, valid)
                floor = background.image if floor is None else floor
                one = partial(
                    self._frame,
                    stack=stack,
                    background=background,
                    floor=None if p == 0 else floor,
                    in_box=in_box,
                    valid=valid,
                    thin=thin,
                )
                desc = f"pass {p + 1}/{self.passes}"
                done = progress.track(pool.map(one, range(n)), total=n, description=desc)
                for i, mask in enumerate(done):
                    masks[i] = mask
                valid = ~np.stack([cv2.dilate(m.astype(np.uint8), grow) > 0 for m in masks])
        out = np.zeros((n, height, width), dtype=bool)
        out[:, y0:y1, x0:x1] = masks
        return out

    def _frame(
        self,
        i: int,
        *,
        stack: npt.NDArray[np.uint8],
        background: Background,
        floor: Floats | None,
        in_box: Mask,
        valid: Mask,
        thin: bool,
    ) -> Mask:
        """Frame `i`'s mask of one pass: the first pass's seed where `floor` is None (the
        first pass's background, which the later passes take as the floor), else the final
        difference."""
        # GrabCut's k-means draws from OpenCV's random generator, one per thread: seeded
        # per frame, a mask does not depend on which thread made it, or after which frame.
        cv2.setRNGSeed(i)
        frame = stack[i].astype(np.float32) / background.gains[i]
        if floor is None:
            return self._seed(frame, background.image, in_box[i], valid[i])
        return self._difference(frame, background, in_box[i], valid[i], floor=floor, thin=thin)

    def _evidence(
        self,
        frame: npt.NDArray[np.float32],
        background: npt.NDArray[np.float32],
        outside: npt.NDArray[np.bool_],
        *shadows: ShadowModel,
    ) -> tuple[npt.NDArray[np.float32], list[npt.NDArray[np.bool_]]]:
        """The colour difference in noise units, and the mask of each shadow test
        (`shadows`, default the strict one)."""
        noise = noise_level(frame, background, outside)
        return evidence(frame, background, noise, shadows or (self.shadows,))

    def _difference(
        self,
        frame: npt.NDArray[np.float32],
        model: Background,
        in_box: npt.NDArray[np.bool_],
        outside: npt.NDArray[np.bool_],
        *,
        floor: npt.NDArray[np.float32],
        thin: bool,
    ) -> npt.NDArray[np.bool_]:
        """The final mask: thresholded difference, cast shadows cut away, edges re-decided,
        and where the floor was rarely seen, what is not of the floor's colour
        (`UNSEEN_CHROMA_TOL`; `floor` is the first pass's background).

        The strict shadow test misses much of a cast shadow next to the robot (the video's
        chroma is blurred there); a looser one catches it but also thin grey parts. So the
        loose shadow seeds GrabCut's background (its colour model keeps the robot's dark
        parts), and difference pixels that are not even loosely shadow-like (rails, thin
        parts GrabCut's smoothness drops) are added back. Where the floor was never seen,
        both shadow tests reach deeper (`UNSEEN_SHADOW_RATIO`). With `thin` (a small
        robot), the difference's ring around the result is added too and holes over
        never-seen background are filled (`thin_parts`).
        """
        background = model.image
        diff, (shadow, cast, deep, deep_cast) = self._evidence(
            frame,
            background,
            outside,
            self.shadows,
            self.cast_shadows,
            self.unseen_shadows,
            self.unseen_cast_shadows,
        )
        never = ~model.seen
        shadow |= never & deep
        cast |= never & deep_cast
        difference = _clean(
            (diff > self.options.threshold) & ~shadow & in_box, self.options.max_hole_px
        )
        mask = difference
        if mask.sum() >= 30 and self.options.grabcut_iters > 0:
            sure = _sure(diff > 2.5 * self.options.threshold, mask)
            mask = self._grabcut(frame, mask, sure, cast & ~shadow, in_box) | (mask & ~cast)
            if thin:
                mask = recover_thin_parts(mask, difference)
        rarely = model.seen_in_under(RARELY_SEEN) & in_box
        off_colour = rarely & chroma_differs(frame, floor, UNSEEN_CHROMA_TOL)
        mask = refine_edges(frame, _clean(mask | off_colour, self.options.max_hole_px))
        if thin:
            mask = fill_unseen_holes(mask, model.seen)
        return mask & in_box

    def _grabcut(
        self,
        frame: npt.NDArray[np.float32],
        fg: npt.NDArray[np.bool_],
        sure: npt.NDArray[np.bool_],
        reject: npt.NDArray[np.bool_],
        in_box: npt.NDArray[np.bool_],
    ) -> npt.NDArray[np.bool_]:
        """GrabCut in the box: `fg` probable robot, `sure` robot, `reject` background."""
        gc = np.full(fg.shape, cv2.GC_PR_BGD, dtype=np.uint8)
        gc[fg] = cv2.GC_PR_FGD
        gc[sure] = cv2.GC_FGD
        gc[reject & ~sure] = cv2.GC_BGD
        gc[~in_box] = cv2.GC_BGD
        image = np.clip(frame, 0, 255).astype(np.uint8)
        bgd = np.zeros((1, 65), np.float64)
        fgd = np.zeros((1, 65), np.float64)
        mode = cv2.GC_INIT_WITH_MASK
        cv2.grabCut(image, gc, (0, 0, 0, 0), bgd, fgd, self.options.grabcut_iters, mode)
        return _clean((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD), self.options.max_hole_px)

    def _seed(
        self,
        frame: npt.NDArray[np.float32],
        background: npt.NDArray[np.float32],
        in_box: npt.NDArray[np.bool_],
        outside: npt.NDArray[np.bool_],
    ) -> npt.NDArray[np.bool_]:
        """A rough mask with a rough background: difference seeds, GrabCut in the box."""
        diff, (shadow,) = self._evidence(frame, background, outside)
        fg = (diff > self.options.seed_threshold) & ~shadow & in_box
        fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, disk(1)) > 0
        if fg.sum() < 30 or self.options.grabcut_iters <= 0:
            return _clean(fg, self.options.max_hole_px)
        sure = _sure(diff > 2.5 * self.options.seed_threshold, fg)
        return self._grabcut(frame, fg, sure, shadow, in_box)


def _sure(strong: npt.NDArray[np.bool_], fg: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Strong-difference robot pixels, eroded: GrabCut's fixed foreground."""
    return np.asarray(cv2.erode((strong & fg).astype(np.uint8), disk(2)) > 0)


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
