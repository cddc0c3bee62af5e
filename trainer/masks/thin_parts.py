"""Thin parts of a robot seen from afar: what the shadow test and GrabCut take away.

From a far camera a bumper or a rail is a dark bar 1-2 px thick. Its pixels blend with
the floor into darkened floor colour, which the loose cast-shadow test takes for shadow,
and GrabCut's smoothness drops such bars anyway. On simulated Husky captures 4.4 m away
(robot box ~79 px) this cost the silhouettes their bumpers, and the missing robot pixels,
not the false ones, set the pose error: stage poses on masks with only their misses
(truth & mask) kept cam2 seed 0's 0.86 deg tilt; with only their false pixels
(truth | mask) it gave 0.11 deg. Up close (box ~144 px) it is the other way round: the bars
are thick enough to survive and a ring of extra pixels is shadow at the robot's base, which
moved the spin axis 1.3-2.4 cm. So these repairs run for small robots only
(`SMALL_ROBOT_PX`); docs/lab/2026-12-24-poses-sessions.md, "the far camera's masks", has the
measurements.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

Mask = npt.NDArray[np.bool_]

SMALL_ROBOT_PX = 110.0
"""Median box size (longer side, pixels) under which the robot's thin parts are recovered.
Measured at 79 px (on) and 144 px (off) only: the threshold lies between them."""


def robot_size_px(boxes: npt.NDArray[np.float64]) -> float:
    """The robot's size in the image: the median over frames of its box's longer side,
    boxes (N, 4) as x0, y0, x1, y1. Compared with `SMALL_ROBOT_PX`."""
    return float(np.median(np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])))


def recover_thin_parts(mask: Mask, difference: Mask) -> Mask:
    """`mask` plus the one-pixel (4-connected) ring of `difference` around it.

    `difference` holds the pixels that differ from the background and that the strict
    shadow test does not explain; next to the robot they are its thin parts."""
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    ring = cv2.dilate(mask.astype(np.uint8), cross) > 0
    out: Mask = mask | (difference & ring)
    return out


def fill_unseen_holes(mask: Mask, seen: Mask, min_unseen: float = 0.5) -> Mask:
    """`mask` with its enclosed holes filled where the background was mostly never seen.

    There the background is inpainted, so a robot part of the floor's colour reads as a
    hole; a real gap in the silhouette shows floor that other frames saw."""
    count, found = cv2.connectedComponents((~mask).astype(np.uint8), connectivity=4)
    labels = np.asarray(found, dtype=np.int64)
    size = np.bincount(labels.ravel(), minlength=count)
    unseen = np.bincount(labels.ravel(), weights=(~seen).ravel(), minlength=count)
    fill = unseen >= min_unseen * np.maximum(size, 1)
    fill[0] = False  # label 0 is the mask itself
    fill[np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))] = False
    out: Mask = mask | fill[labels]
    return out
