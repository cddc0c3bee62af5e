"""A printed chessboard calibration target: its inner corners and its paper, in its own frame.

Board frame (as OpenCV's calibration takes it): origin at the first inner corner, x along a
row of inner corners, y down the columns, z = x cross y (into the board, away from a
camera that faces its printed side). Corners are ordered row by row, `cols` to a row, as
`cv2.findChessboardCornersSB(image, (cols, rows))` returns them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nerfoot.geometry.types import Points3


@dataclass(frozen=True)
class ChessBoard:
    """`cols` x `rows` inner corners, `square_m` apart, printed with a white margin
    `margin_squares` squares wide around the pattern (the detectors need one)."""

    cols: int
    rows: int
    square_m: float
    margin_squares: float = 1.0

    def object_points(self) -> Points3:
        """The inner corners (cols * rows, 3), metres, z = 0, in detection order."""
        ii, jj = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        xy = np.stack([ii.ravel(), jj.ravel()], axis=1).astype(np.float64) * self.square_m
        return np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=1)

    def paper(self) -> tuple[float, float, float, float]:
        """The sheet's extent (x0, y0, x1, y1), metres, board frame."""
        edge = (1.0 + self.margin_squares) * self.square_m
        x1 = (self.cols - 1) * self.square_m + edge
        y1 = (self.rows - 1) * self.square_m + edge
        return -edge, -edge, x1, y1
