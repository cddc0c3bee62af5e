"""Settings of the radiance field and its training, with the two profiles of `nerfoot train`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

REFINE_MODES = ("off", "se3", "plane")


@dataclass(frozen=True)
class NerfSettings:
    """What the field looks like and how it is trained (every field is hashed by the runner)."""

    density_res: int = 128
    """Density voxels along the robot box's longest side (the others scale with the box)."""
    feature_res: int = 64
    """Feature voxels along the longest side (colour varies slower than occupancy)."""
    feature_dim: int = 12
    """Channels of the feature grid, fed to the view-dependent colour MLP."""
    hidden: int = 32
    """Width of the colour MLP's one hidden layer (on 2 CPU cores the MLP dominates a step)."""
    iterations: int = 3000
    """Gradient steps of training."""
    max_seconds: float = 300.0
    """Training stops at this wall time even before `iterations` (0 = no limit)."""
    batch_rays: int = 4096
    """Rays per gradient step."""
    lr_grid: float = 0.1
    """Adam learning rate of the density and feature grids (decays x0.1 over training)."""
    lr_mlp: float = 3e-3
    """Adam learning rate of the colour MLP."""
    lr_pose: float = 1e-3
    """Adam learning rate of the pose corrections (radians and metres)."""
    init_opacity: float = 0.01
    """Opacity of one voxel-length of the hull at the start (low: empty until proven full)."""
    sparsity: float = 1e-3
    """Weight of the penalty on mean sample opacity (clears floaters inside the hull)."""
    mask_weight: float = 0.5
    """Weight of the loss pulling accumulated opacity to the mask (silhouette supervision)."""
    mask_band_px: int = -1
    """Width of the ring just outside each mask whose label is not trusted; -1: 1 px for a
    small robot, 0 up close (`trainer.nerf.training_views.edge_ring_px`). A far robot's masks miss
    its thin parts there (bumpers, tyre rims, docs/poses.md), and as background rays those
    pixels carve the robot away and pull the poses with it. Ring pixels train unlabelled:
    each renders over its own colour, so the field may hold matter there only of the
    pixel's colour (a missed dark bumper, not bright floor)."""
    tv_weight: float = 1e-5
    """Weight of total variation on the density grid (smooth, hole-free surfaces)."""
    coarse_scale: float = 0.25
    """Training starts with grids at this fraction of their resolution (coarse to fine)."""
    upsample_at: tuple[float, ...] = (0.08, 0.2)
    """Fractions of training (`Trainer.progress`: of `iterations`, or of `max_seconds` when
    that binds first) at which the grids double, up to their full resolution."""
    step_ratio: float = 0.5
    """Ray-march step as a fraction of a density voxel."""
    refine: str = "plane"
    """Joint pose refinement: "off", "se3" (free correction per frame) or "plane" (the spin
    constraint; measured better than se3 at 5 degrees of spin-angle error, docs/nerf.md)."""
    held_tilt: tuple[tuple[float, float, float], ...] = ()
    """Camera-frame directions along which the plane refinement keeps the floor normal of
    the given poses: where the scene's lines know it better than the images
    (`trainer.poses.scene_lines`)."""
    spin_harmonics: int = 0
    """Heading waves (1..k turns per spin) the plane refinement learns on top of the
    per-frame angles (`trainer.nerf.pose_model.PlanePoses.spin`)."""
    pose_warmup: int = 100
    """Iterations before pose corrections start to move (the field first gets coarse shape);
    when the time budget binds, the same share of it."""
    holdout_every: int = 8
    """Every k-th posed frame is held out for the metrics, never trained on (0 or 1: none)."""
    eval_frames: int = 6
    """Held-out frames rendered for PSNR/SSIM (evenly spread over the held-out ones)."""
    test_pose_iterations: int = 60
    """Steps aligning held-out poses to the frozen field before the metrics (refine != off)."""
    hull_dilate_px: int = 3
    """Mask dilation before carving the visual hull (tolerates pose and mask errors)."""
    hull_tolerance: float = 0.1
    """Fraction of views that may see a hull voxel outside their mask (robust to outliers)."""
    hull_views: int = 40
    """At most this many training views carve the hull."""
    box_margin: float = 0.03
    """Metres added around the carved hull's box."""
    prune_every: int = 200
    """Iterations between dropping hull voxels the field has emptied (faster marching)."""
    checkpoint_every: int = 250
    """Iterations between checkpoints (an interrupted training resumes from the last)."""
    seed: int = 0
    """Random seed of initialisation and ray sampling."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> NerfSettings:
        """Settings from a dict; unknown keys are an error (typos must not pass silently)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(obj) - known)
        if unknown:
            raise ValueError(f"unknown nerf settings: {', '.join(unknown)}")
        values: dict[str, Any] = {k: _tuples(v) for k, v in obj.items()}
        settings = replace(cls(), **values)
        if settings.refine not in REFINE_MODES:
            raise ValueError(f"refine must be one of {REFINE_MODES}, not {settings.refine!r}")
        if settings.mask_band_px < -1:
            raise ValueError(f"mask_band_px must be -1 (auto) or >= 0, not {settings.mask_band_px}")
        return settings


PROFILES: dict[str, dict[str, Any]] = {
    # The time budget binds long before 3000 steps on a CPU, and the coarse grids step 2-3x
    # faster, so the default marks gave them a third of the steps. These marks (3 % and 10 %
    # of the budget) took the demo capture's footprint from IoU 0.91-0.92 to 0.949
    # (docs/lab/2026-12-24-nerf-sessions.md, "The quick profile's resolution schedule").
    "quick": {"iterations": 3000, "max_seconds": 300.0, "upsample_at": (0.03, 0.1)},
    "full": {
        "density_res": 160,
        "feature_res": 80,
        "iterations": 12000,
        "max_seconds": 0.0,
        "eval_frames": 16,
    },
}
"""Overrides of the defaults per `nerfoot train --profile`."""


def _tuples(value: Any) -> Any:
    """JSON's lists as the settings' (nested) tuples."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value
