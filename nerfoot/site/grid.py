"""The grid of floor poses the reach experiment judges and the goals are drawn from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry.base import BaseGeometry

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PoseGrid:
    """Floor poses (camera floor frame): cell (row, col) indices and headings."""

    poses: F64
    """(N, 3) x, y, yaw, each cell's headings together."""
    cells: npt.NDArray[np.intp]
    """(N, 2) the (row, col) of each pose's cell in `shape`."""
    shape: tuple[int, int]
    origin: tuple[float, float]
    """Floor (x, y) of cell (0, 0)'s centre."""
    cell_m: float
    headings: int

    @property
    def pose_area_m2(self) -> float:
        """Floor one admitted pose stands for: its cell's area over the headings."""
        return self.cell_m**2 / self.headings


def pose_grid(region: BaseGeometry, cell_m: float, headings: int) -> PoseGrid:
    """Every cell centre (multiples of `cell_m`) inside `region`, at `headings` evenly
    spaced headings."""
    c = cell_m
    x0, y0, x1, y1 = region.bounds
    i0, j0 = math.ceil(y0 / c), math.ceil(x0 / c)
    ys = np.arange(i0, math.floor(y1 / c) + 1) * c
    xs = np.arange(j0, math.floor(x1 / c) + 1) * c
    gx, gy = np.meshgrid(xs, ys)
    inside = shapely.contains_xy(region, gx, gy)
    rows, cols = np.nonzero(inside)
    yaw = np.arange(headings) * (2.0 * math.pi / headings)
    n, h = len(rows), len(yaw)
    poses = np.column_stack(
        [np.repeat(gx[rows, cols], h), np.repeat(gy[rows, cols], h), np.tile(yaw, n)]
    )
    cells = np.repeat(np.column_stack([rows, cols]), h, axis=0)
    return PoseGrid(poses, cells, (len(ys), len(xs)), (j0 * c, i0 * c), cell_m, headings)
