"""What a capture's frames show, measured in one pass over them (no frame is kept but the
few the contact sheet draws): the robot's window for the turn estimate, sharpness and
clipped pixels inside each box, and the background's shift against the first frame."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.capture import Box, Capture
from trainer.capture.turn import describe

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]

DESCRIPTOR_SIDE = 64
"""The robot's window is shrunk to this many pixels on its longer side for the turn
estimate: the same returns as at full size on the simulated captures, 20-200x faster."""
DESCRIPTOR_BLUR_PX = 1.0
"""Gaussian smoothing of the window before shrinking: sensor noise out, the robot's detail in."""
DARK_LEVEL = 8
"""Grey levels at or below this are clipped to black (a sensor's black level plus noise)."""
BRIGHT_LEVEL = 247
"""Grey levels at or above this are clipped to white."""
SHAKE_WIDTH = 320
"""Frames are shrunk to this width for the background alignment (shifts are scaled back)."""
SHAKE_MARGIN = 0.5
"""The robot's window is grown by this fraction of the robot's size on each side before it
is left out of the background alignment: its cast shadow moves with it."""
SHEET_FRAMES = 16


@dataclass
class FrameMeasures:
    """Per-frame figures of a capture (lists indexed as the frames they cover)."""

    descriptors: list[npt.NDArray[np.float64]] = field(default_factory=list)
    sharpness: dict[int, float] = field(default_factory=dict)
    """variance of the Laplacian inside the box, per boxed frame"""
    clipped_dark: dict[int, float] = field(default_factory=dict)
    clipped_bright: dict[int, float] = field(default_factory=dict)
    shift_px: dict[int, float] = field(default_factory=dict)
    """the background's shift against the first frame, image pixels"""
    sheet: dict[int, Image] = field(default_factory=dict)


def union_window(boxes: dict[int, Box], width: int, height: int) -> tuple[int, int, int, int]:
    """The pixel window (x0, y0, x1, y1), exclusive ends, that every box lies in."""
    b = np.array([box.as_array() for box in boxes.values()])
    x0 = max(0, int(np.floor(b[:, 0].min())))
    y0 = max(0, int(np.floor(b[:, 1].min())))
    x1 = min(width, int(np.ceil(b[:, 2].max())) + 1)
    y1 = min(height, int(np.ceil(b[:, 3].max())) + 1)
    return x0, y0, x1, y1


def robot_size_px(boxes: dict[int, Box]) -> float:
    """The robot's size in the image: the median of its boxes' sqrt(width x height)."""
    return float(np.median([np.sqrt(b.width * b.height) for b in boxes.values()]))


def _descriptor(grey: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
    smooth = cv2.GaussianBlur(grey, (0, 0), DESCRIPTOR_BLUR_PX)
    scale = min(1.0, DESCRIPTOR_SIDE / max(smooth.shape))
    size = (max(1, round(smooth.shape[1] * scale)), max(1, round(smooth.shape[0] * scale)))
    small = cv2.resize(smooth, size, interpolation=cv2.INTER_AREA)
    return describe(np.asarray(small, dtype=np.float32))


class _Background:
    """The background's shift against the first frame: ECC (translation) on shrunk grey
    frames with the robot's grown window masked out; ECC's correlation is blind to the
    light's gain and offset, so flicker does not move it."""

    def __init__(self, cap: Capture, window: tuple[int, int, int, int], grow: float) -> None:
        self.scale = min(1.0, SHAKE_WIDTH / cap.camera.width)
        w = max(1, round(cap.camera.width * self.scale))
        h = max(1, round(cap.camera.height * self.scale))
        self.size = (w, h)
        mask = np.full((h, w), 255, np.uint8)
        x0, y0, x1, y1 = (round(v * self.scale) for v in window)
        g = round(grow * self.scale)
        mask[max(0, y0 - g) : y1 + g, max(0, x0 - g) : x1 + g] = 0
        self.mask = mask
        self.reference: npt.NDArray[np.float32] | None = None

    def shift(self, grey: npt.NDArray[np.float32]) -> float:
        """The shift of this frame's background, full-size pixels (0 for the first)."""
        small = np.asarray(cv2.resize(grey, self.size, interpolation=cv2.INTER_AREA), np.float32)
        if self.reference is None:
            self.reference = small
            return 0.0
        warp: npt.NDArray[np.float32] = np.eye(2, 3, dtype=np.float32)
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
        try:
            _, found = cv2.findTransformECC(
                self.reference, small, warp, cv2.MOTION_TRANSLATION, criteria, self.mask, 5
            )
        except cv2.error:
            log.debug("background alignment did not converge")
            return float("inf")
        return float(np.hypot(found[0, 2], found[1, 2])) / self.scale


def measure(cap: Capture) -> FrameMeasures:
    """Every per-frame figure of `cap`, reading its frames once."""
    out = FrameMeasures()
    window = union_window(cap.boxes, cap.camera.width, cap.camera.height)
    x0, y0, x1, y1 = window
    background = _Background(cap, window, SHAKE_MARGIN * robot_size_px(cap.boxes))
    sheet = set(np.linspace(0, cap.frame_count - 1, SHEET_FRAMES).round().astype(int).tolist())
    for i, img in cap.read_frames():
        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        out.descriptors.append(_descriptor(grey[y0:y1, x0:x1].astype(np.float32)))
        out.shift_px[i] = background.shift(grey.astype(np.float32))
        if i in sheet:
            out.sheet[i] = img
        box = cap.boxes.get(i)
        if box is None:
            continue
        bx0, by0 = max(0, round(box.x1)), max(0, round(box.y1))
        inside = grey[by0 : round(box.y2) + 1, bx0 : round(box.x2) + 1]
        if inside.size == 0:
            continue
        out.sharpness[i] = float(cv2.Laplacian(inside, cv2.CV_64F).var())
        out.clipped_dark[i] = float(np.mean(inside <= DARK_LEVEL))
        out.clipped_bright[i] = float(np.mean(inside >= BRIGHT_LEVEL))
    return out
