"""The radiance field: a dense density grid, a coarser feature grid and a tiny colour MLP.

A pure-PyTorch hash grid is too slow on a laptop CPU; dense grids sampled with
`grid_sample` are a handful of fused kernels per step and train in minutes on 2 cores
(DVGO-style). Density is an optical depth per voxel length, so it does not depend on the
ray-march step; colour is view-dependent through a degree-2 spherical-harmonics encoding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional

SH_DIM = 9
BLOCK = 4
"""Hull voxels per side of a block of the coarse occupancy that ray marching skips with."""

SPLIT_MIN_POINTS = 8192
"""Fewer points than this per thread are sampled in one piece (splitting costs more)."""

Shape3 = tuple[int, int, int]


def grid_shape(extent: tuple[float, float, float], res: int) -> tuple[int, int, int]:
    """Voxels (nx, ny, nz) with `res` along the longest side, the others in proportion."""
    longest = max(extent)
    nx, ny, nz = (max(4, round(res * e / longest)) for e in extent)
    return nx, ny, nz


def sample_grid(grid: Tensor, coords: Tensor) -> Tensor:
    """Trilinear samples (C, M) of a grid (1, C, D, H, W) at coordinates (M, 3) in [-1, 1].

    ATen's 3-D grid sampler on a CPU runs one thread per batch item, so with one item the
    second core of a laptop sat idle through the costliest kernels of a step. The points
    are split into one batch item per thread over the grid expanded (not copied): the
    feature grid's backward took half the time on 2 threads. A grid of several channels is
    read channels-last (a copy per call), so a corner is one cache line, not one per
    channel: 0.8x the time on one thread (docs/lab/2026-12-24-nerf-sessions.md, "a faster
    step"). The parameter itself stays contiguous: fused Adam was 4x slower on a
    channels-last one.
    """
    channels, m = grid.shape[1], coords.shape[0]
    cpu = grid.device.type == "cpu"
    if cpu and channels > 1:
        grid = grid.contiguous(memory_format=torch.channels_last_3d)
    parts = torch.get_num_threads() if cpu else 1
    if parts < 2 or m < parts * SPLIT_MIN_POINTS:
        out = functional.grid_sample(grid, coords.view(1, 1, 1, m, 3), align_corners=True)
        return out.view(channels, m)
    per = -(-m // parts)
    padded = functional.pad(coords, (0, 0, 0, per * parts - m))
    out = functional.grid_sample(
        grid.expand(parts, -1, -1, -1, -1), padded.view(parts, 1, 1, per, 3), align_corners=True
    )
    return out.view(parts, channels, per).permute(1, 0, 2).reshape(channels, -1)[:, :m]


def sh_encoding(dirs: Tensor) -> Tensor:
    """Real spherical harmonics up to degree 2 of unit directions (M, 3) -> (M, 9)."""
    x, y, z = dirs.unbind(-1)
    return torch.stack(
        [
            torch.full_like(x, 0.28209479),
            0.48860251 * y,
            0.48860251 * z,
            0.48860251 * x,
            1.09254843 * x * y,
            1.09254843 * y * z,
            0.31539157 * (3.0 * z * z - 1.0),
            1.09254843 * x * z,
            0.54627421 * (x * x - y * y),
        ],
        dim=-1,
    )


class RadianceField(nn.Module):
    """Density and view-dependent colour inside an axis-aligned box of the robot frame.

    `box_min`/`box_max` are the centres of the first and last voxels (grid_sample's
    `align_corners=True`); `occupancy` is the visual hull at full density resolution:
    samples outside it are never evaluated.
    """

    box_min: Tensor
    box_max: Tensor
    occupancy: Tensor

    def __init__(
        self,
        box_min: Tensor,
        box_max: Tensor,
        *,
        density_res: int,
        feature_res: int,
        feature_dim: int,
        hidden: int,
        init_opacity: float = 0.01,
        step_ratio: float = 0.5,
    ) -> None:
        super().__init__()
        self.step_ratio = step_ratio
        """Ray-march step as a fraction of `voxel_length`."""
        self.register_buffer("box_min", box_min.to(torch.float32).clone())
        self.register_buffer("box_max", box_max.to(torch.float32).clone())
        extent = tuple(float(e) for e in (box_max - box_min))
        nx, ny, nz = grid_shape((extent[0], extent[1], extent[2]), density_res)
        fx, fy, fz = grid_shape((extent[0], extent[1], extent[2]), feature_res)
        raw0 = math.log(math.expm1(-math.log1p(-init_opacity)))
        self.density = nn.Parameter(torch.full((1, 1, nz, ny, nx), raw0))
        self.features = nn.Parameter(torch.zeros(1, feature_dim, fz, fy, fx))
        self.mlp = nn.Sequential(
            nn.Linear(feature_dim + SH_DIM, hidden),
            nn.ReLU(inplace=True),
            nn.Linear(hidden, 3),
        )
        self.register_buffer("occupancy", torch.ones(nz, ny, nx, dtype=torch.bool))
        self._blocks: Tensor | None = None
        self.unit_length = float(self.voxel.min())
        """Optical depth is per this length (the full-resolution voxel), whatever the grid."""

    @property
    def voxel(self) -> Tensor:
        """Density voxel size (3,) in metres."""
        n = torch.tensor(
            self.density.shape[4:1:-1], dtype=torch.float32, device=self.box_min.device
        )
        return (self.box_max - self.box_min) / (n - 1)

    @property
    def voxel_length(self) -> float:
        """The smallest side of a density voxel of the current grid, metres."""
        return float(self.voxel.min())

    def _grid_coords(self, pts: Tensor) -> Tensor:
        """Points (M, 3) to grid_sample coordinates (M, 3) in [-1, 1]."""
        return (pts - self.box_min) / (self.box_max - self.box_min) * 2.0 - 1.0

    def optical_depth(self, pts: Tensor) -> Tensor:
        """Optical depth per `unit_length` (M,) at points (M, 3): softplus of the density grid."""
        return functional.softplus(sample_grid(self.density, self._grid_coords(pts))[0])

    def color(self, pts: Tensor, dirs: Tensor) -> Tensor:
        """RGB (M, 3) in [0, 1] at points (M, 3) seen along unit directions (M, 3)."""
        feat = sample_grid(self.features, self._grid_coords(pts)).t()
        return torch.sigmoid(self.mlp(torch.cat([feat, sh_encoding(dirs)], dim=-1)))

    def reframe(self, origin: Sequence[float], factor: float = 1.0) -> None:
        """The same field in a robot frame whose origin moved to `origin` (old coordinates,
        metres) and whose lengths are multiplied by `factor`: p' = factor (p - origin), as
        `trainer.nerf.plane.rescale_robot_frame` moves the poses.

        Optical depth is per `unit_length`, which scales with the box, so every ray through
        the moved field sees the same opacity and colour as through the original.
        """
        with torch.no_grad():
            o = torch.tensor(list(origin), dtype=self.box_min.dtype, device=self.box_min.device)
            self.box_min.copy_(factor * (self.box_min - o))
            self.box_max.copy_(factor * (self.box_max - o))
        self.unit_length *= factor

    def set_occupancy(self, occupancy: Tensor) -> None:
        """Replace the hull (nz, ny, nx) bool; the coarse blocks follow."""
        self.occupancy.copy_(occupancy)
        self._blocks = None

    @property
    def hull_cell(self) -> Tensor:
        """Size (3,) of a hull voxel, metres."""
        nz, ny, nx = self.occupancy.shape
        n = torch.tensor([nx, ny, nz], dtype=torch.float32, device=self.box_min.device)
        return (self.box_max - self.box_min) / (n - 1)

    @property
    def block_length(self) -> float:
        """The shortest side of a coarse occupancy block, metres."""
        return BLOCK * float(self.hull_cell.min())

    def _lookup(self, grid: Tensor, pts: Tensor, div: int) -> Tensor:
        # Float floor and one flat gather: int64 floor division and 3-tensor advanced
        # indexing were a tenth of a training step on a CPU (torch.profiler).
        cell = torch.round((pts - self.box_min) / self.hull_cell)
        idx = torch.floor(cell / div) if div > 1 else cell
        nz, ny, nx = grid.shape
        size = torch.tensor([nx, ny, nz], dtype=idx.dtype, device=pts.device)
        inside = ((idx >= 0) & (idx < size)).all(dim=-1)
        i = torch.minimum(idx.clamp(min=0), size - 1).long()
        flat = (i[:, 2] * ny + i[:, 1]) * nx + i[:, 0]
        return inside & grid.reshape(-1)[flat]

    def occupied(self, pts: Tensor) -> Tensor:
        """Whether points (M, 3) fall in an occupied hull voxel (nearest), False outside."""
        return self._lookup(self.occupancy, pts, 1)

    def block_occupied(self, pts: Tensor) -> Tensor:
        """Whether points (M, 3) fall in (or next to) a block holding any hull voxel."""
        if self._blocks is None or self._blocks.device != self.occupancy.device:
            occ = self.occupancy[None, None].float()
            blocks = functional.max_pool3d(occ, BLOCK, stride=BLOCK, ceil_mode=True)
            blocks = functional.max_pool3d(blocks, 3, stride=1, padding=1)
            self._blocks = blocks[0, 0] > 0
        return self._lookup(self._blocks, pts, BLOCK)

    def resize(
        self, density_shape: tuple[int, int, int], feature_shape: tuple[int, int, int]
    ) -> None:
        """Resample both grids (trilinear) to new (nz, ny, nx) shapes: coarse-to-fine training."""
        with torch.no_grad():
            d = functional.interpolate(
                self.density, size=density_shape, mode="trilinear", align_corners=True
            )
            f = functional.interpolate(
                self.features, size=feature_shape, mode="trilinear", align_corners=True
            )
        self.density = nn.Parameter(d.contiguous())
        self.features = nn.Parameter(f.contiguous())

    def total_variation(self) -> Tensor:
        """Mean squared difference of neighbouring density values (a smoothness prior)."""
        d = self.density
        return (
            (d[:, :, 1:] - d[:, :, :-1]).pow(2).mean()
            + (d[:, :, :, 1:] - d[:, :, :, :-1]).pow(2).mean()
            + (d[..., 1:] - d[..., :-1]).pow(2).mean()
        )
