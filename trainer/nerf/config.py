"""Settings of the radiance field and its training (stage nerf's `field`, stage poses'
`photometric`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from trainer.pipeline.settings import Settings

RefineMode = Literal["off", "se3", "plane"]


class NerfSettings(Settings):
    """What the field looks like and how it is trained (every field is hashed by the runner)."""

    density_res: int = Field(
        default=128,
        description=(
            "Density voxels along the robot box's longest side (the others scale with the box)."
        ),
    )
    feature_res: int = Field(
        default=64,
        description="Feature voxels along the longest side (colour varies slower than occupancy).",
    )
    feature_dim: int = Field(
        default=12,
        description="Channels of the feature grid, fed to the view-dependent colour MLP.",
    )
    hidden: int = Field(
        default=32,
        description=(
            "Width of the colour MLP's one hidden layer (on 2 CPU cores the MLP dominates a step)."
        ),
    )
    iterations: int = Field(
        default=1500,
        description=(
            "Gradient steps of training, its whole budget: every schedule is a fraction of it. "
            "1500 keeps about the 5 minutes of the 300-second budget it replaces on 2 CPU cores: "
            "ten `make demo` runs made 636-1976 steps in that time, median 1439 "
            "(docs/lab/2026-12-24-budgets.md)."
        ),
    )
    max_seconds: float = Field(
        default=0.0,
        ge=0.0,
        description=(
            "Opt-in wall-time cap: training stops there even before `iterations`, with a "
            "warning, and the result then depends on the machine's speed and load. 0 (the "
            "default): no cap, the same inputs and seed give the same field."
        ),
    )
    batch_rays: int = Field(default=4096, description="Rays per gradient step.")
    lr_grid: float = Field(
        default=0.1,
        description=(
            "Adam learning rate of the density and feature grids (decays x0.1 over training)."
        ),
    )
    lr_mlp: float = Field(default=3e-3, description="Adam learning rate of the colour MLP.")
    lr_pose: float = Field(
        default=1e-3,
        description="Adam learning rate of the pose corrections (radians and metres).",
    )
    init_opacity: float = Field(
        default=0.01,
        description=(
            "Opacity of one voxel-length of the hull at the start (low: empty until proven full)."
        ),
    )
    sparsity: float = Field(
        default=1e-3,
        description=(
            "Weight of the penalty on mean sample opacity (clears floaters inside the hull)."
        ),
    )
    mask_weight: float = Field(
        default=0.5,
        description=(
            "Weight of the loss pulling accumulated opacity to the mask (silhouette supervision)."
        ),
    )
    mask_band_px: int = Field(
        default=-1,
        ge=-1,
        description=(
            "Width of the ring just outside each mask whose label is not trusted; -1: 1 px for a "
            "small robot, 0 up close (`trainer.nerf.training_views.edge_ring_px`). A far robot's "
            "masks miss its thin parts there (bumpers, tyre rims, docs/poses.md), and as "
            "background rays those pixels carve the robot away and pull the poses with it. Ring "
            "pixels train unlabelled: each renders over its own colour, so the field may hold "
            "matter there only of the pixel's colour (a missed dark bumper, not bright floor)."
        ),
    )
    tv_weight: float = Field(
        default=1e-5,
        description="Weight of total variation on the density grid (smooth, hole-free surfaces).",
    )
    coarse_scale: float = Field(
        default=0.25,
        description=(
            "Training starts with grids at this fraction of their resolution (coarse to fine)."
        ),
    )
    upsample_at: tuple[float, ...] = Field(
        default=(0.08, 0.2),
        description=(
            "Fractions of `iterations` at which the grids double, up to their full resolution."
        ),
    )
    step_ratio: float = Field(
        default=0.5,
        description="Ray-march step as a fraction of a density voxel.",
    )
    refine: RefineMode = Field(
        default="plane",
        description=(
            'Joint pose refinement: "off", "se3" (free correction per frame) or "plane" (the spin '
            "constraint; measured better than se3 at 5 degrees of spin-angle error, "
            "docs/nerf.md)."
        ),
    )
    held_tilt: tuple[tuple[float, float, float], ...] = Field(
        default=(),
        description=(
            "Camera-frame directions along which the plane refinement keeps the floor normal of "
            "the given poses: where the scene's lines know it better than the images "
            "(`trainer.poses.scene_lines`)."
        ),
    )
    spin_harmonics: int = Field(
        default=0,
        description=(
            "Heading waves (1..k turns per spin) the plane refinement learns on top of the "
            "per-frame angles (`trainer.nerf.pose_model.PlanePoses.spin`)."
        ),
    )
    pose_warmup: int = Field(
        default=100,
        description=(
            "Iterations before pose corrections start to move (the field first gets coarse shape)."
        ),
    )
    holdout_every: int = Field(
        default=8,
        description=(
            "Every k-th posed frame is held out for the metrics, never trained on (0 or 1: none)."
        ),
    )
    eval_frames: int = Field(
        default=6,
        description=(
            "Held-out frames rendered for PSNR/SSIM (evenly spread over the held-out ones)."
        ),
    )
    test_pose_iterations: int = Field(
        default=60,
        description=(
            "Steps aligning held-out poses to the frozen field before the metrics (refine != off)."
        ),
    )
    hull_dilate_px: int = Field(
        default=3,
        description=(
            "Mask dilation before carving the visual hull (tolerates pose and mask errors)."
        ),
    )
    hull_tolerance: float = Field(
        default=0.1,
        description=(
            "Fraction of views that may see a hull voxel outside their mask (robust to outliers)."
        ),
    )
    hull_views: int = Field(
        default=40,
        description="At most this many training views carve the hull.",
    )
    box_margin: float = Field(
        default=0.03,
        description="Metres added around the carved hull's box.",
    )
    prune_every: int = Field(
        default=200,
        description=(
            "Iterations between dropping hull voxels the field has emptied (faster marching)."
        ),
    )
    checkpoint_every: int = Field(
        default=250,
        description=(
            "Iterations between checkpoints (an interrupted training resumes from the last)."
        ),
    )
    seed: int = Field(default=0, description="Random seed of initialisation and ray sampling.")
