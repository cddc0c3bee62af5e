"""Temporal consistency: a frame whose mask disagrees with both neighbours is repaired.

The robot turns only a few degrees between frames, so neighbouring silhouettes overlap
closely. Where the two neighbours agree with each other much better than with the frame
between them, that frame's mask is an outlier (a lighting flash, a bad box) and is
replaced by the three-frame majority vote.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import mask_iou


def repair_outliers(
    masks: npt.NDArray[np.bool_], margin: float = 0.08, min_agreement: float = 0.85
) -> tuple[npt.NDArray[np.bool_], list[int]]:
    """Masks with outlier frames replaced by the majority of (t-1, t, t+1); and which frames."""
    out = masks.copy()
    repaired: list[int] = []
    for t in range(1, len(masks) - 1):
        prev, cur, nxt = masks[t - 1], masks[t], masks[t + 1]
        agree = mask_iou(prev, nxt)
        if agree < min_agreement:
            continue
        if max(mask_iou(cur, prev), mask_iou(cur, nxt)) < agree - margin:
            out[t] = (prev & nxt) | (cur & (prev | nxt))
            repaired.append(t)
    return out, repaired
