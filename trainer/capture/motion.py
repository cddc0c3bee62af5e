"""What moves in a spin capture: OpenCV's MOG2 or KNN background subtractor over the clip.

The subtractor learns over the whole clip first, then labels every frame against what it
learned (learning rate 0), so the first frames are judged like the last. Its first image
initialises the model at full weight (whatever it shows stays a background mode), so it
starts from the clip's per-pixel median, not from frame 0: a person in frame 0 would
otherwise be background there. Shadows (the
subtractors' 127) are not motion of the robot's body and are dropped here.
"""

from __future__ import annotations

import logging
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import disk

log = logging.getLogger(__name__)

Method = Literal["mog2", "knn"]
METHODS: tuple[Method, ...] = ("mog2", "knn")
Stack = npt.NDArray[np.uint8]
"""(N, H, W, 3) BGR frames"""
Masks = npt.NDArray[np.bool_]
"""(N, H, W) one mask per frame"""

FOREGROUND = 255
"""The subtractors' label of foreground (127 marks shadows, 0 background)."""
SPECK_RADIUS_PX = 1
"""Opening radius that removes single-pixel noise from the foreground: sensor noise and
codec artefacts flip isolated pixels, a body in motion covers many."""


def subtractor(method: Method, frames: int) -> cv2.BackgroundSubtractor:
    """A fresh OpenCV background subtractor with shadow detection, its history the clip."""
    if method == "mog2":
        return cv2.createBackgroundSubtractorMOG2(history=frames, detectShadows=True)
    return cv2.createBackgroundSubtractorKNN(history=frames, detectShadows=True)


def moving(stack: Stack, method: Method) -> Masks:
    """(N, H, W) what differs from the clip's learned background in each frame, shadows
    and specks removed."""
    sub = subtractor(method, len(stack))
    sub.apply(np.median(stack, axis=0).astype(np.uint8))
    for frame in stack:
        sub.apply(frame)
    kernel = disk(SPECK_RADIUS_PX)
    out = np.empty(stack.shape[:3], dtype=bool)
    for i, frame in enumerate(stack):
        fg = (sub.apply(frame, learningRate=0) == FOREGROUND).astype(np.uint8)
        out[i] = cv2.morphologyEx(fg, cv2.MORPH_OPEN, kernel) > 0
    log.debug("%s: %.3f%% of pixels moving", method, 100.0 * float(out.mean()))
    return out
