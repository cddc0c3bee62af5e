"""The robot followed from a box the user gives on the first frame: OpenCV's MIL tracker.

opencv-python-headless (5.1 here) ships MIL, Nano, ViT and DaSiamRPN trackers in its main
module; CSRT and KCF live in the contrib build, and Nano, ViT and DaSiamRPN need network
weights downloaded, so MIL (`cv2.TrackerMIL.create`, alias `cv2.TrackerMIL_create`) is the
one that runs from the wheel alone. MIL keeps its first box's size and drifts: it says
where the robot is, not how big its box is.
"""

from __future__ import annotations

import logging
import math

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError
from nerfoot.formats.capture import Box

log = logging.getLogger(__name__)

Stack = npt.NDArray[np.uint8]


TRACK_SIDE_PX = 40.0
"""The robot's box is tracked in frames shrunk until its longer side is about this long:
MIL's cost grows with the box's pixels (0.2 s a frame for a 70 px box), and a few dozen
pixels across are what its Haar features need to tell the robot from the floor."""


def _rect(box: Box, scale: float) -> tuple[int, int, int, int]:
    """OpenCV's (x, y, w, h) of the whole pixels inside a box, in frames shrunk by `scale`."""
    x, y = math.ceil((box.x1 + 0.5) * scale), math.ceil((box.y1 + 0.5) * scale)
    w = max(1, math.floor((box.x2 + 0.5) * scale) - x)
    h = max(1, math.floor((box.y2 + 0.5) * scale) - y)
    return x, y, w, h


def track(stack: Stack, first: Box) -> list[Box | None]:
    """The tracker's box in every frame from `first` on frame 0; None where it lost the robot."""
    h, w = stack.shape[1:3]
    if first.x1 < -0.5 or first.y1 < -0.5 or first.x2 > w - 0.5 or first.y2 > h - 0.5:
        raise InputError(f"box {first} lies outside the {w}x{h} image", field="--box")
    scale = min(1.0, TRACK_SIDE_PX / max(first.width, first.height))
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    tracker = cv2.TrackerMIL.create()
    tracker.init(cv2.resize(stack[0], size, interpolation=cv2.INTER_AREA), _rect(first, scale))
    out: list[Box | None] = [first]
    for frame in stack[1:]:
        small = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
        ok, (x, y, bw, bh) = tracker.update(small)
        corners = (x / scale - 0.5, y / scale - 0.5, (x + bw) / scale - 0.5, (y + bh) / scale - 0.5)
        out.append(Box(*corners) if ok else None)
    lost = sum(b is None for b in out)
    if lost:
        log.warning("the tracker lost the robot in %d of %d frames", lost, len(out))
    return out
