"""Volume rendering of the field along rays: march, cull in two passes, composite.

Samples lie only inside the visual hull. A first pass without gradients evaluates density
alone and drops samples whose contribution `T * alpha` is negligible (behind a surface or
in empty space); only the survivors are evaluated with gradients and colour. Samples are
packed ray by ray (no padded rays x steps tensor): marching skips empty coarse blocks.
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
) -> tuple[Tensor, Tensor, Tensor]:
    """Samples inside the hull, packed ray by ray in order: ray index (M,), distance (M,),
    point (M, 3).

    Rays are first marched in segments of about half a coarse block; only segments in
    occupied blocks are split into `step`-long samples and tested against the hull. Which
    samples a ray takes carries no gradient (the distances are quadrature, not geometry):
    `render_rays` places the survivors of the cull on the rays once, with gradients.
    """
    device = rays.origins.device
    with torch.no_grad():
        origins, dirs = rays.origins.detach(), rays.dirs.detach()
        near, far = box_intervals(field, RayBatch(origins, dirs))
        n_rays = origins.shape[0]
        per = max(1, int(field.block_length / 2.0 / step))
        seg = per * step
        count = torch.where(far > near, torch.ceil((far - near) / seg), 0.0).long()
        ray_c = torch.repeat_interleave(torch.arange(n_rays, device=device), count)
        j_c = torch.arange(len(ray_c), device=device) - (torch.cumsum(count, 0) - count)[ray_c]
        mid = near[ray_c] + (j_c + 0.5) * seg
        busy = field.block_occupied(origins[ray_c] + mid[:, None] * dirs[ray_c])
        ray_c, j_c = ray_c[busy], j_c[busy]
        ray_f = ray_c.repeat_interleave(per)
        j_f = j_c.repeat_interleave(per) * per + torch.arange(per, device=device).repeat(len(j_c))
        offset = (
            torch.rand(n_rays, device=device)
            if jitter
            else torch.full((n_rays,), 0.5, device=device)
        )
        t = near[ray_f] + (j_f + offset[ray_f]) * step
        inside = t < far[ray_f]
        ray_f, t = ray_f[inside], t[inside]
        pts = origins[ray_f] + t[:, None] * dirs[ray_f]
        keep = field.occupied(pts)
        return ray_f[keep], t[keep], pts[keep]


def _weights(depth: Tensor, ray_idx: Tensor, n_rays: int) -> tuple[Tensor, Tensor]:
    """Per-sample compositing weights and opacities from optical depths packed ray by ray.

    Transmittance is an exclusive cumulative sum within each ray: a global cumulative sum
    (in float64, so long batches keep precision) minus its value at the ray's first sample.
    """
    counts = torch.bincount(ray_idx, minlength=n_rays)
    starts = torch.cumsum(counts, 0) - counts
    d64 = depth.double()
    before = torch.cumsum(d64, 0) - d64
    before = before - before[starts[ray_idx]]
    alpha = 1.0 - torch.exp(-depth)
    return torch.exp(-before).to(depth.dtype) * alpha, alpha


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
    ray_idx, t, pts = _march(field, rays, step, jitter)
    with torch.no_grad():
        depth = field.optical_depth(pts) * scale
        w, _ = _weights(depth, ray_idx, n_rays)
        keep = w > CULL_WEIGHT
    ray_idx, t = ray_idx[keep], t[keep]
    # index_select: its backward sums a ray's samples in order (`pool_rays`).
    dirs = rays.dirs.index_select(0, ray_idx)
    pts = rays.origins.index_select(0, ray_idx) + t[:, None] * dirs
    depth = field.optical_depth(pts) * scale
    w, alpha = _weights(depth, ray_idx, n_rays)
    out_rgb = torch.zeros(n_rays, 3, device=pts.device)
    lit = slice(None) if colour is None else colour[ray_idx]
    rgb = field.color(pts[lit], dirs[lit])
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
