"""Where the robot spins: the region of the image that moves in many frames of the clip.

A robot spinning in place sweeps the same region all clip long; a person walking through
covers each pixel for a few frames only. So the pixels that move in a good share of the
frames, their connected region that moves the most, its convex hull (the robot's core, covered
in every frame, never moves), mark the robot's spot.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.capture import Box
from nerfoot.geometry import disk

log = logging.getLogger(__name__)

JOIN_SHARE = 0.03
"""Pieces of the spin zone closer than this share of the image diagonal are one zone (a
robot spans 10 % of it or more in a usable capture)."""

Mask = npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class SpinZone:
    """The robot's spot in the image: a filled region and its box."""

    mask: Mask
    """(H, W) the region"""
    box: Box
    size_px: float
    """the region's longer side: the robot's size before its boxes are known"""


def hull(mask: Mask) -> Mask:
    """The convex hull of a mask's pixels, filled (empty for an empty mask)."""
    out = np.zeros(mask.shape, np.uint8)
    points = cv2.findNonZero(mask.astype(np.uint8))
    if points is not None:
        cv2.fillConvexPoly(out, cv2.convexHull(points), 1)
    return out > 0


def busiest_component(mask: Mask, weight: npt.NDArray[np.int64]) -> Mask:
    """The 8-connected region of `mask` with the largest sum of `weight` (empty if none)."""
    count, labels = cv2.connectedComponents(mask.astype(np.uint8))
    if count < 2:
        return np.zeros(mask.shape, bool)
    sums = np.bincount(labels.ravel(), weights=weight.ravel(), minlength=count)
    return np.asarray(labels == 1 + int(np.argmax(sums[1:])))


def spin_zone(moving: npt.NDArray[np.bool_], min_share: float) -> SpinZone | None:
    """The spot where something moves in at least `min_share` of the frames (at least 2),
    or None when nothing does."""
    frames = len(moving)
    count = moving.sum(axis=0)
    often = count >= max(2, math.ceil(min_share * frames))
    # The robot's often-moving pixels come in pieces (its rim, parts of a different
    # colour): join pieces closer than a share of the image, then keep the busiest.
    gap = disk(max(1, round(JOIN_SHARE * math.hypot(*moving.shape[1:]))))
    joined = cv2.morphologyEx(often.astype(np.uint8), cv2.MORPH_CLOSE, gap) > 0
    region = hull(busiest_component(joined, count) & often)
    box = Box.of_mask(region)
    if box is None:
        return None
    log.debug("spin zone %s (%d px)", box, int(region.sum()))
    return SpinZone(region, box, max(box.width, box.height))


def box_zone(boxes: list[Box], shape: tuple[int, int]) -> SpinZone:
    """The region a list of boxes covers (a tracker's), as a zone."""
    region = np.zeros(shape, np.uint8)
    for b in boxes:
        x1, y1 = math.ceil(b.x1), math.ceil(b.y1)
        x2, y2 = math.floor(b.x2), math.floor(b.y2)
        region[max(y1, 0) : max(y2 + 1, 0), max(x1, 0) : max(x2 + 1, 0)] = 1
    box = Box.of_mask(region > 0)
    assert box is not None, "box_zone needs at least one box inside the image"
    return SpinZone(region > 0, box, max(box.width, box.height))
