"""Volume rendering of the field along rays: march, cull in two passes, composite.

Samples lie only inside the visual hull. A first pass without gradients evaluates density
alone and drops samples whose contribution `T * alpha` is negligible (behind a surface or
in empty space); only the survivors are evaluated with gradients and colour. The samples
of a batch are kept in a padded (rays, steps) layout so that transmittance is a plain
cumulative sum along each row.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from trainer.nerf.field import RadianceField

CULL_WEIGHT = 5e-4
"""Samples contributing less than this to their pixel are skipped in the gradient pass."""


@dataclass
class RayBatch:
    """Rays in the robot frame: origins and unit directions (R, 3)."""

    origins: Tensor
    dirs: Tensor


@dataclass
class Rendered:
    """What a batch of rays renders to: colour on black (R, 3), opacity (R,), and the
    opacities of the evaluated samples (for the sparsity penalty)."""

    rgb: Tensor
    opacity: Tensor
    sample_alpha: Tensor


def box_intervals(field: RadianceField, rays: RayBatch) -> tuple[Tensor, Tensor]:
    """Entry and exit distances (R,) of the rays through the field's box (exit <= entry: miss)."""
    inv = 1.0 / torch.where(rays.dirs.abs() < 1e-9, torch.full_like(rays.dirs, 1e-9), rays.dirs)
    t0 = (field.box_min - rays.origins) * inv
    t1 = (field.box_max - rays.origins) * inv
    near = torch.minimum(t0, t1).amax(dim=-1).clamp(min=0.0)
    far = torch.maximum(t0, t1).amin(dim=-1)
    return near, far


def _march(
    field: RadianceField, rays: RayBatch, step: float, jitter: bool
) -> tuple[Tensor, Tensor, Tensor, int]:
    """Samples inside the hull: ray index, step index, points (M, 3), and the step count."""
    near, far = box_intervals(field, rays)
    hit = far > near
    n_rays = rays.origins.shape[0]
    if not bool(hit.any()):
        empty = torch.zeros(0, dtype=torch.long, device=near.device)
        return empty, empty, torch.zeros(0, 3, device=near.device), 1
    steps = int(torch.ceil(((far - near)[hit]).max() / step).item()) + 1
    offset = (
        torch.rand(n_rays, 1, device=near.device)
        if jitter
        else torch.full((n_rays, 1), 0.5, device=near.device)
    )
    t = near[:, None] + (torch.arange(steps, device=near.device)[None, :] + offset) * step
    valid = (t < far[:, None]) & hit[:, None]
    ray_idx, step_idx = valid.nonzero(as_tuple=True)
    ts = t[ray_idx, step_idx]
    pts = rays.origins[ray_idx] + ts[:, None] * rays.dirs[ray_idx]
    keep = field.occupied(pts)
    return ray_idx[keep], step_idx[keep], pts[keep], steps


def _weights(
    depth: Tensor, ray_idx: Tensor, step_idx: Tensor, n_rays: int, steps: int
) -> tuple[Tensor, Tensor]:
    """Per-sample compositing weights and opacities from per-sample optical depths."""
    dense = torch.zeros(n_rays, steps, dtype=depth.dtype, device=depth.device)
    dense = dense.index_put((ray_idx, step_idx), depth)
    before = torch.cumsum(dense, dim=1) - dense
    alpha = 1.0 - torch.exp(-depth)
    return torch.exp(-before[ray_idx, step_idx]) * alpha, alpha


def render_rays(
    field: RadianceField, rays: RayBatch, jitter: bool = False, colour: Tensor | None = None
) -> Rendered:
    """Render rays (gradients flow to the field and, through the rays, to the poses).

    `colour` (R,) bool limits colour to some rays (the others render opacity only, black):
    the colour MLP is the costliest part of a step on a CPU.
    """
    n_rays = rays.origins.shape[0]
    step = field.voxel_length * field.step_ratio
    scale = step / field.unit_length
    ray_idx, step_idx, pts, steps = _march(field, rays, step, jitter)
    with torch.no_grad():
        depth = field.optical_depth(pts.detach()) * scale
        w, _ = _weights(depth, ray_idx, step_idx, n_rays, steps)
        keep = w > CULL_WEIGHT
    ray_idx, step_idx, pts = ray_idx[keep], step_idx[keep], pts[keep]
    depth = field.optical_depth(pts) * scale
    w, alpha = _weights(depth, ray_idx, step_idx, n_rays, steps)
    out_rgb = torch.zeros(n_rays, 3, device=pts.device)
    lit = slice(None) if colour is None else colour[ray_idx]
    rgb = field.color(pts[lit], rays.dirs[ray_idx[lit]])
    out_rgb = out_rgb.index_add(0, ray_idx[lit], w[lit, None] * rgb)
    opacity = torch.zeros(n_rays, device=pts.device).index_add(0, ray_idx, w)
    return Rendered(out_rgb, opacity, alpha)


@torch.no_grad()
def render_chunked(
    field: RadianceField, rays: RayBatch, chunk: int = 16384
) -> tuple[Tensor, Tensor]:
    """Render many rays without gradients, in chunks: colour on black (R, 3), opacity (R,)."""
    rgbs, alphas = [], []
    for i in range(0, rays.origins.shape[0], chunk):
        part = RayBatch(rays.origins[i : i + chunk], rays.dirs[i : i + chunk])
        out = render_rays(field, part)
        rgbs.append(out.rgb)
        alphas.append(out.opacity)
    if not rgbs:
        return torch.zeros(0, 3), torch.zeros(0)
    return torch.cat(rgbs), torch.cat(alphas)
