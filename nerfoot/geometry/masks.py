"""The SPEC's mask metrics: CCR, IoU, and what counts as a failure (no footprint found)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry.types import Mask

MIN_COMPONENT_FRACTION = 0.001
"""A prediction has a footprint when a connected component covers >= 0.1 % of the image."""


def disk(radius: int) -> npt.NDArray[np.uint8]:
    """OpenCV's elliptical structuring element `2 * radius + 1` pixels across: the one
    kernel every mask's erosion, dilation, opening and closing uses."""
    size = (2 * radius + 1, 2 * radius + 1)
    return np.asarray(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, size), dtype=np.uint8)


def _binary(mask: Mask) -> npt.NDArray[np.bool_]:
    return np.asarray(mask, dtype=np.float64) > 0


def ccr(pred: Mask, truth: Mask) -> float:
    """Cross-correlation ratio `sum(P*G) / sqrt(sum(P) * sum(G))`; 0 when either is empty."""
    p, g = _binary(pred), _binary(truth)
    denom = float(np.sqrt(float(p.sum()) * float(g.sum())))
    return float(np.logical_and(p, g).sum()) / denom if denom > 0 else 0.0


def mask_iou(pred: Mask, truth: Mask) -> float:
    """`|P ∩ G| / |P ∪ G|`; 1 when both are empty."""
    p, g = _binary(pred), _binary(truth)
    union = int(np.logical_or(p, g).sum())
    return float(np.logical_and(p, g).sum()) / union if union else 1.0


def has_footprint(pred: Mask, min_fraction: float = MIN_COMPONENT_FRACTION) -> bool:
    """Whether the prediction has a connected component of at least `min_fraction` of the image."""
    p = _binary(pred).astype(np.uint8)
    if not p.any():
        return False
    _, _, stats, _ = cv2.connectedComponentsWithStats(p, connectivity=8)
    return bool(stats[1:, cv2.CC_STAT_AREA].max() >= min_fraction * p.size)
