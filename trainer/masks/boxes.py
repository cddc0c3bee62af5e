"""Boxes for every frame: the capture's, with missing frames interpolated from neighbours."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from nerfoot.formats.capture import Box


def complete_boxes(
    boxes: Mapping[int, Box], frame_count: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """(N, 4) boxes `x1, y1, x2, y2` for all frames, and which of them the capture gave.

    A frame without a box gets the linear interpolation of the nearest boxes before and
    after it (the robot spins in place, so boxes change slowly); ends copy the nearest box.
    """
    given = np.zeros(frame_count, dtype=bool)
    known = sorted(f for f in boxes if 0 <= f < frame_count)
    given[known] = True
    table = np.array([boxes[f].as_array() for f in known], dtype=np.float64)
    frames = np.arange(frame_count, dtype=np.float64)
    out = np.stack([np.interp(frames, known, table[:, k]) for k in range(4)], axis=1)
    return out, given


def roi_of(
    boxes: npt.NDArray[np.float64], margin: float, width: int, height: int
) -> tuple[int, int, int, int]:
    """The pixel region `(x0, y0, x1, y1)` (exclusive ends) covering every box plus a margin."""
    x0 = int(max(0, np.floor(boxes[:, 0].min() - margin)))
    y0 = int(max(0, np.floor(boxes[:, 1].min() - margin)))
    x1 = int(min(width, np.ceil(boxes[:, 2].max() + margin) + 1))
    y1 = int(min(height, np.ceil(boxes[:, 3].max() + margin) + 1))
    return x0, y0, x1, y1


def box_masks(
    boxes: npt.NDArray[np.float64], margin: float, roi: tuple[int, int, int, int]
) -> npt.NDArray[np.bool_]:
    """(N, h, w) masks of each box grown by `margin` pixels, inside the region `roi`."""
    x0, y0, x1, y1 = roi
    u = np.arange(x0, x1, dtype=np.float64)
    v = np.arange(y0, y1, dtype=np.float64)
    inside_u = (u[None, :] >= boxes[:, 0:1] - margin) & (u[None, :] <= boxes[:, 2:3] + margin)
    inside_v = (v[None, :] >= boxes[:, 1:2] - margin) & (v[None, :] <= boxes[:, 3:4] + margin)
    out: npt.NDArray[np.bool_] = inside_v[:, :, None] & inside_u[:, None, :]
    return out
