"""The robot's box in every frame of a spin capture, from the clip alone (no drawn boxes).

`find_boxes(capture or frames)`: OpenCV's MOG2 (or KNN) subtractor finds what moves and
where the robot spins; the robot's pixels are then found against the floor behind it
(`trainer.capture.floor`), and each frame's box is the box of its blob. With the robot's
box on the first frame, OpenCV's MIL tracker says which blob is the robot instead.

A frame is flagged, and left without a box, when it cannot be trusted: something moves
outside the robot's spin zone (a person walking through), the robot's box reaches beyond
what its spin explains (a person merging with its blob), no robot is found, or the
tracker loses the robot or disagrees with the blob. The masks stage interpolates a
flagged frame's box from its neighbours (`trainer.masks.boxes.complete_boxes`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.atomic import write_json
from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, Capture, load_capture, write_boxes
from trainer.capture.floor import robot_masks
from trainer.capture.motion import Method, moving
from trainer.capture.options import BoxesOptions
from trainer.capture.track import track
from trainer.capture.zone import SpinZone, box_zone, spin_zone

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]
Masks = npt.NDArray[np.bool_]

NO_ROBOT = "no robot found"
OUTSIDE = "motion outside the spin zone"
BEYOND = "box beyond the spin"
LOST = "tracker lost the robot"
DISAGREE = "tracker and blob disagree"


@dataclass(frozen=True, eq=False)
class BoxesResult:
    """Boxes found in a clip: per frame a box or the reason it has none."""

    method: str
    """the subtractor, and `+mil` where the tracker followed a given first box"""
    frame_count: int
    boxes: dict[int, Box]
    flagged: dict[int, str]
    """frame -> why it has no box"""

    def summary(self) -> dict[str, Any]:
        """What `boxes.json` holds: method, frames boxed, flagged frames and their reasons."""
        reasons: dict[str, int] = {}
        for why in self.flagged.values():
            reasons[why] = reasons.get(why, 0) + 1
        return {
            "method": self.method,
            "frames": self.frame_count,
            "frames_boxed": len(self.boxes),
            "frames_flagged": len(self.flagged),
            "reasons": reasons,
            "flagged": [{"frame": f, "reason": self.flagged[f]} for f in sorted(self.flagged)],
        }


def _stack(frames: Capture | Iterable[Image]) -> Image:
    stack = frames.load_frames() if isinstance(frames, Capture) else np.stack(list(frames))
    if stack.ndim != 4 or stack.shape[3] != 3 or stack.dtype != np.uint8:
        raise InputError(
            f"expected BGR uint8 frames, got {stack.dtype} {stack.shape}", field="frames"
        )
    if len(stack) < 3:
        raise InputError(f"need at least 3 frames, got {len(stack)}", field="frames")
    return stack


def _rect_mask(box: Box | None, shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    region = np.zeros(shape, bool)
    if box is not None:
        region[
            max(round(box.y1), 0) : round(box.y2) + 1, max(round(box.x1), 0) : round(box.x2) + 1
        ] = True
    return region


def _spin_limits(
    boxes: dict[int, Box], spread: float, tolerance: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per edge (x1, y1, x2, y2): the range the spin explains, from the edges' deciles
    over the clip (a person merging with the robot's blob in a few frames moves them
    little) widened by `spread` times the range between them and by `tolerance` pixels.

    Deciles, not the median and MAD: an edge reaches its extremes in a few frames of
    each turn, up to 8 MADs from its median on simulated captures, but no further than
    0.06 of the robot's size beyond its deciles."""
    table = np.array([b.as_array() for b in boxes.values()])
    low, high = np.percentile(table, [10.0, 90.0], axis=0)
    grow = spread * (high - low) + tolerance
    return low - grow, high + grow


def _largest_blob(mask: npt.NDArray[np.bool_]) -> int:
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
    return int(stats[1:, cv2.CC_STAT_AREA].max()) if count > 1 else 0


def _flag(
    masks: Masks,
    motion: Masks,
    tracked: list[Box | None] | None,
    opts: BoxesOptions,
) -> tuple[dict[int, Box], dict[int, str]]:
    """Each frame's box, or why it has none."""
    found = {i: b for i, m in enumerate(masks) if (b := Box.of_mask(m)) is not None}
    flagged = {i: NO_ROBOT for i in range(len(masks)) if i not in found}
    if tracked is not None:
        for i, t in enumerate(tracked):
            if t is None:
                flagged[i] = LOST
            elif i in found and t.iou(found[i]) < opts.track_agreement:
                flagged[i] = DISAGREE
    if not found:
        return {}, flagged
    size = float(np.median([max(b.width, b.height) for b in found.values()]))
    area = float(np.median([masks[i].sum() for i in found]))
    lo, hi = _spin_limits(found, opts.spread, opts.margin_frac * size)
    grow = opts.zone_margin_frac * size
    zone = _rect_mask(Box(lo[0] - grow, lo[1] - grow, hi[2] + grow, hi[3] + grow), masks.shape[1:])
    for i in range(len(masks)):
        if i in flagged:
            continue
        if _largest_blob(motion[i] & ~zone) >= opts.min_blob_frac * area:
            flagged[i] = OUTSIDE
        elif np.any(found[i].as_array() < lo) or np.any(found[i].as_array() > hi):
            flagged[i] = BEYOND
    return {i: b for i, b in found.items() if i not in flagged}, flagged


def find_boxes(
    frames: Capture | Iterable[Image],
    *,
    method: Method | None = None,
    first_box: Box | None = None,
    options: BoxesOptions | None = None,
) -> BoxesResult:
    """The robot's box in every frame of a spin clip, and the frames it flags (no box).

    `frames`: a `Capture` (its boxes are not used) or the clip's BGR uint8 frames in order.
    `method`: `mog2` or `knn`, the OpenCV subtractor (default `options.method`).
    `first_box`: the robot's box on frame 0, when known: an OpenCV MIL tracker then says
    which blob is the robot, and frames where tracker and blob disagree are flagged.
    Boxes follow boxes.csv's convention: pixel edges, so a one-pixel robot at (u, v) has
    the box (u - 0.5, v - 0.5, u + 0.5, v + 0.5).
    """
    opts = options or BoxesOptions()
    if method is not None:
        opts = opts.model_copy(update={"method": method})
    stack = _stack(frames)
    shape = (stack.shape[1], stack.shape[2])
    motion = moving(stack, opts.method)
    tracked: list[Box | None] | None = None
    zone: SpinZone | None
    if first_box is None:
        zone = spin_zone(motion, opts.zone_share)
        anchors = [] if zone is None else [zone.mask] * len(stack)
    else:
        tracked = track(stack, first_box)
        zone = box_zone([b for b in tracked if b is not None], shape)
        anchors = [_rect_mask(b, shape) for b in tracked]
    name = opts.method if tracked is None else f"{opts.method}+mil"
    if zone is None:
        log.warning("nothing moves in the clip: no robot to box")
        return BoxesResult(name, len(stack), {}, dict.fromkeys(range(len(stack)), NO_ROBOT))
    masks = robot_masks(stack, motion, zone, anchors, opts)
    boxes, flagged = _flag(masks, motion, tracked, opts)
    log.info("%s: %d of %d frames boxed, %d flagged", name, len(boxes), len(stack), len(flagged))
    return BoxesResult(name, len(stack), boxes, flagged)


BOXES_JSON = "boxes.json"
"""Beside boxes.csv: the method, the frames boxed and the frames flagged with why."""


def box_capture(
    root: Path, *, method: Method | None = None, first_box: Box | None = None
) -> BoxesResult:
    """Find the boxes of the capture in `root` and write them: boxes.json always, boxes.csv
    (atomically) where a frame got a box, else left as it was. `nerfoot boxes` and
    `nerfoot record` both end here."""
    capture = load_capture(root, boxes=False)
    result = find_boxes(capture, method=method, first_box=first_box)
    write_json(capture.root / BOXES_JSON, result.summary())  # no path: it may be a temporary
    if result.boxes:
        write_boxes(capture.root / capture.boxes_file, result.boxes)
    else:
        log.error("no frame got a box; %s left as it was", capture.root / capture.boxes_file)
    return result
