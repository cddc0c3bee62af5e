"""Chessboard views of a recording: the board's inner corners found in a frame, and the
choice of views a calibration uses (those unlike the ones already kept)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry.board import ChessBoard
from nerfoot.geometry.types import Pixels

log = logging.getLogger(__name__)

SUBPIX_WINDOW_FRACTION = 0.3
"""cornerSubPix's half window as a fraction of the corner spacing in the image: it holds
the corner's four edges and stays clear of the next corners."""
SUBPIX_HALF_WINDOW_PX = (2, 10)
"""Bounds of that half window: below 2 px there are too few gradients to average, above
10 px a large board gains nothing but time."""
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
MIN_VIEW_CHANGE = 0.02
"""A view is kept only where its corners lie, on average, this fraction of the image
diagonal away from those of every view kept before: a board held still gives one view,
not fifty copies that would weigh one pose fifty times."""


@dataclass(frozen=True, eq=False)
class View:
    """The board's inner corners (cols * rows, 2) in one frame, in detection order."""

    frame: int
    corners: Pixels


def find_corners(image: npt.NDArray[np.uint8], board: ChessBoard) -> Pixels | None:
    """The inner corners of the whole board in a BGR image, or None where it is not found.

    `findChessboardCornersSB` finds the board robustly (blur, noise, uneven light), but its
    corners alone biased the focal length by +0.8 % on simulated views; `cornerSubPix`'s
    gradient refinement of them took that to 0.02 % (docs/lab/2026-12-24-lens-calibration.md).
    """
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCornersSB(
        gray, (board.cols, board.rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    grid = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    spacing = min(
        float(np.linalg.norm(np.diff(grid, axis=1), axis=2).min()),
        float(np.linalg.norm(np.diff(grid, axis=0), axis=2).min()),
    )
    lo, hi = SUBPIX_HALF_WINDOW_PX
    half = int(np.clip(SUBPIX_WINDOW_FRACTION * spacing, lo, hi))
    refined = cv2.cornerSubPix(
        gray, corners.astype(np.float32), (half, half), (-1, -1), _SUBPIX_CRITERIA
    )
    return np.asarray(refined, dtype=np.float64).reshape(-1, 2)


def view_change(a: Pixels, b: Pixels, diagonal: float) -> float:
    """How far apart two views' corners lie on average, as a fraction of the image diagonal
    (a board turned half round, which a symmetric board allows, counts as the same view)."""
    same = float(np.linalg.norm(a - b, axis=1).mean())
    turned = float(np.linalg.norm(a - b[::-1], axis=1).mean())
    return min(same, turned) / diagonal


def is_new(view: View, kept: Sequence[View], diagonal: float) -> bool:
    """Whether `view` differs by `MIN_VIEW_CHANGE` from every view in `kept`."""
    return all(view_change(view.corners, k.corners, diagonal) >= MIN_VIEW_CHANGE for k in kept)


def spread_out(views: Sequence[View], count: int, diagonal: float) -> list[View]:
    """At most `count` of `views`, chosen greedily to be as unlike each other as possible
    (farthest-point sampling from the first), in frame order."""
    if len(views) <= count:
        return list(views)
    chosen = [0]
    nearest = np.array([view_change(v.corners, views[0].corners, diagonal) for v in views])
    while len(chosen) < count:
        pick = int(np.argmax(nearest))
        chosen.append(pick)
        change = [view_change(v.corners, views[pick].corners, diagonal) for v in views]
        nearest = np.minimum(nearest, change)
    log.info("kept %d of %d distinct views, the most unlike each other", count, len(views))
    return [views[i] for i in sorted(chosen)]
