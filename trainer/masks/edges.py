"""Sub-pixel-correct silhouette edges: a pixel near the edge is robot when mostly robot.

Lens blur and the video's chroma subsampling mix the robot's and the floor's colours over
one or two pixels at the silhouette's edge, so a colour-difference threshold (which fires
at a small fraction of robot colour) grows the silhouette by about a pixel where the
contrast is high. Near the edge, a pixel's colour is modelled as the blend
alpha * robot + (1 - alpha) * floor, with the robot's colour taken from the nearest pixel
well inside the mask and the floor's from the nearest pixel well outside it (both in the
same frame, so shadows and lighting match); the pixel is robot when alpha > 1/2, as a
renderer's or an annotator's label is.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import disk

Mask = npt.NDArray[np.bool_]


def _nearest(target: Mask) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
    """For every pixel: (row, col) of the nearest `target` pixel, and its distance."""
    dist, found = cv2.distanceTransformWithLabels(
        (~target).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    labels = np.asarray(found, dtype=np.int64)
    ys, xs = np.nonzero(target)
    table = np.zeros((int(labels.max()) + 1, 2), dtype=np.int64)
    table[labels[ys, xs]] = np.column_stack([ys, xs])
    return table[labels], np.asarray(dist, dtype=np.float32)


def refine_edges(
    frame: npt.NDArray[np.float32],
    mask: Mask,
    *,
    reach_px: int = 2,
    min_contrast: float = 20.0,
    max_gap_px: float = 4.0,
) -> Mask:
    """`mask` with the pixels within `reach_px` of its edge re-decided by their blend.

    Pixels whose robot and floor colours differ by less than `min_contrast` (grey levels),
    or whose nearest clear robot/floor pixel is farther than `max_gap_px` (thin parts),
    keep their label.
    """
    m = mask.astype(np.uint8)
    inner = cv2.erode(m, disk(reach_px)) > 0
    outer = cv2.dilate(m, disk(reach_px)) == 0
    if not inner.any() or not outer.any():
        return mask
    band = ~inner & ~outer
    smooth = cv2.blur(frame, (3, 3))
    in_at, in_dist = _nearest(inner)
    out_at, out_dist = _nearest(outer)
    ys, xs = np.nonzero(band)
    robot = smooth[in_at[ys, xs, 0], in_at[ys, xs, 1]]
    floor = smooth[out_at[ys, xs, 0], out_at[ys, xs, 1]]
    span = robot - floor
    norm2 = np.einsum("ij,ij->i", span, span)
    alpha = np.einsum("ij,ij->i", frame[ys, xs] - floor, span) / np.maximum(norm2, 1e-6)
    sure = (
        (norm2 > min_contrast**2)
        & (in_dist[ys, xs] <= max_gap_px)
        & (out_dist[ys, xs] <= max_gap_px)
    )
    out = mask.copy()
    out[ys[sure], xs[sure]] = alpha[sure] > 0.5
    return out
