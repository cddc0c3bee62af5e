"""Training the field on masked rays, jointly refining the poses, with checkpoints.

Every robot ray gets a random background colour: it must then render opaque, and a
pixel outside the mask must render empty, so the field learns the robot alone. The ring
just outside a far robot's masks, whose labels miss its thin parts, renders over its own
colour instead (`NerfSettings.mask_band_px`). Held-out views (every k-th frame) are never
trained on; with pose refinement their poses are first aligned to the frozen field (as
pose-refining NeRFs are evaluated), then rendered for PSNR/SSIM.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch.nn import functional

from nerfoot import atomic
from trainer.nerf.camera_view import render_view
from trainer.nerf.config import NerfSettings
from trainer.nerf.field import RadianceField, grid_shape
from trainer.nerf.hull import visual_hull
from trainer.nerf.metrics import view_metrics
from trainer.nerf.plane import Poses, rescale_robot_frame, spin_axis
from trainer.nerf.pose_model import PlanePoses, PoseModel, make_pose_model
from trainer.nerf.render import render_rays
from trainer.nerf.store import default_device, new_field
from trainer.nerf.training_views import (
    RayPool,
    Views,
    camera_dirs,
    edge_ring_px,
    pool_rays,
    ray_pool,
)

log = logging.getLogger(__name__)

Track = Callable[[Iterable[int], int], Iterator[int]]
"""A progress wrapper: `track(items, total)` yields the items."""

Probe = tuple[Callable[[RadianceField], float], tuple[float, ...]]
"""A reading of the field and the progress marks (0..1) at which training takes it
(`train_field`'s `probe`)."""

CHECKPOINT_FORMAT = 1
_PRUNE_OPACITY = 1e-3


@dataclass
class TrainResult:
    """The trained field, every frame's refined pose, and the held-out metrics."""

    field: RadianceField
    poses: dict[int, npt.NDArray[np.float64]]
    metrics: dict[str, Any]
    heldout: list[int]
    previews: list[tuple[int, npt.NDArray[np.float32], npt.NDArray[np.float32]]] = field(
        default_factory=list
    )
    """(frame, masked truth, render) of the evaluated held-out views."""
    readings: dict[float, float] = field(default_factory=dict)
    """The probe's readings of the field by the progress (0..1) at which each was taken."""


def recentre(result: TrainResult, frames: list[int]) -> npt.NDArray[np.float64]:
    """Move the robot frame's origin onto the spin axis fitted to the refined poses of
    `frames` (SPEC: origin under the spin axis): the field's box and every pose shift with
    it, so renders are unchanged. A pose error that put the axis off is corrected here,
    after refinement made the poses agree with the images. Returns the shift (x, y)."""
    offset = spin_axis(np.stack([result.poses[f] for f in frames]))
    origin = [float(offset[0]), float(offset[1]), 0.0]
    result.field.reframe(origin)
    moved = rescale_robot_frame(np.stack([result.poses[f] for f in result.poses]), origin)
    result.poses = dict(zip(result.poses, moved, strict=True))
    result.metrics["axis_shift_m"] = [round(float(v), 5) for v in offset]
    log.info("robot frame moved onto the fitted spin axis by %s m", np.round(offset, 4).tolist())
    return offset


def split_views(n: int, every: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Positions of the training and held-out views: every `every`-th view is held out."""
    idx = np.arange(n)
    held = (idx % every == every // 2) if every > 1 else np.zeros(n, bool)
    return idx[~held], idx[held]


def build_field(train: Views, pose_model: PoseModel, settings: NerfSettings) -> RadianceField:
    """A field over the visual hull carved from the training views at their initial poses."""
    hull = visual_hull(
        train.masks,
        pose_model.poses(),
        train.camera,
        shape_res=max(16, settings.density_res // 2),
        dilate_px=settings.hull_dilate_px,
        tolerance=settings.hull_tolerance,
        margin=settings.box_margin,
        max_views=settings.hull_views,
    )
    fld = new_field(torch.as_tensor(hull.box_min), torch.as_tensor(hull.box_max), settings)
    occ = torch.as_tensor(hull.occupancy, dtype=torch.float32)[None, None]
    occ = functional.interpolate(occ, size=tuple(fld.density.shape[2:]), mode="nearest")
    occ = functional.max_pool3d(occ, 3, stride=1, padding=1)
    fld.set_occupancy(occ[0, 0] > 0)
    return fld


def _batch_loss(
    fld: RadianceField,
    poses: PoseModel,
    pool: RayPool,
    dirs: torch.Tensor,
    idx: torch.Tensor,
    *,
    settings: NerfSettings,
    gen: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Loss of one ray batch (photometric on a random background or, in the untrusted ring,
    on the pixel's own colour; mask; sparsity) and the robot rays' colour MSE."""
    R, t = poses()
    inside = pool.inside[idx]
    robot = inside > 0.5
    ring = pool.ring[idx]
    out = render_rays(fld, pool_rays(R, t, pool, dirs, idx), jitter=True, colour=robot | ring)
    # Robot rays: colour over a random background (opacity must reach 1 to hide it).
    # Background rays would only teach "be empty": the mask term says that without colour.
    # Unlabelled ring rays: over their own colour, so only off-colour matter costs.
    lit = robot | ring
    obs = pool.rgb[idx][lit]
    bg = torch.rand(int(lit.sum()), 3, generator=gen, device=idx.device)
    bg = torch.where(ring[lit][:, None], obs, bg)
    pred = out.rgb[lit] + (1.0 - out.opacity[lit])[:, None] * bg
    err = (pred - obs).pow(2)
    labelled = ~ring
    mask_err = (out.opacity[labelled] - inside[labelled]).pow(2).sum() / len(idx)
    loss = err.mean() + settings.mask_weight * mask_err
    if out.sample_alpha.numel():
        loss = loss + settings.sparsity * out.sample_alpha.mean()
    return loss, err[~ring[lit]].mean()


class Trainer:
    """The optimisation of one field and its training poses; resumable from a checkpoint."""

    def __init__(
        self,
        train: Views,
        settings: NerfSettings,
        device: torch.device,
        anchor_frame: int | None = None,
        probe: Probe | None = None,
    ) -> None:
        # The untrusted ring's width is resolved here, so checkpoints hold the one used.
        settings = settings.model_copy(
            update={"mask_band_px": edge_ring_px(train.masks, settings.mask_band_px)}
        )
        self.settings = settings
        self.device = device
        anchor = None
        if anchor_frame is not None and len(train.frames):
            anchor = int(np.argmin(np.abs(np.asarray(train.frames) - anchor_frame)))
        poses = make_pose_model(
            settings.refine, train.poses, anchor, settings.held_tilt, settings.spin_harmonics
        )
        self.poses = poses.to(device)
        self.field = build_field(train, self.poses, settings).to(device)
        self.pool = ray_pool(train, device, settings.mask_band_px)
        self.dirs = camera_dirs(train.camera).to(device)
        self.gen = torch.Generator(device=device).manual_seed(settings.seed)
        self.iteration = 0
        self.seconds = 0.0
        self.probe = probe
        self.readings: dict[float, float] = {}
        self.schedule = _resolution_schedule(self.field, settings)
        self.field.resize(*self.schedule[0][1:])
        self.optimizer = self._make_optimizer(None)

    def _groups(self) -> list[dict[str, Any]]:
        s = self.settings
        groups: list[dict[str, Any]] = [
            {"params": [self.field.density, self.field.features], "lr": s.lr_grid},
            {"params": list(self.field.mlp.parameters()), "lr": s.lr_mlp},
        ]
        pose_params = [p for p in self.poses.parameters() if p.requires_grad]
        if pose_params:
            groups.append({"params": pose_params, "lr": s.lr_pose})
        return groups

    def _make_optimizer(self, old: torch.optim.Adam | None) -> torch.optim.Adam:
        """A fused Adam over grids, MLP and poses; keeps `old`'s moments of unchanged params."""
        groups = self._groups()
        self.base_lrs = [g["lr"] for g in groups]
        opt = torch.optim.Adam(groups, betas=(0.9, 0.99), eps=1e-15, fused=True)
        if old is not None:
            for p, st in old.state.items():
                if any(p is q for g in groups for q in g["params"]):
                    opt.state[p] = st
        return opt

    def progress(self) -> float:
        """How far training is, 0..1, by steps: every schedule (resolution, learning-rate
        decay, the probe's marks) follows the steps, never the clock, so the same inputs and
        seed train the same field on any machine under any load."""
        return min(1.0, self.iteration / max(1, self.settings.iterations))

    def _level(self) -> int:
        shape = tuple(self.field.density.shape[2:])
        return max(i for i, (_, d, _) in enumerate(self.schedule) if d == shape or i == 0)

    def _maybe_upsample(self) -> None:
        level = self._level()
        if level + 1 < len(self.schedule) and self.progress() >= self.schedule[level + 1][0]:
            _, density_shape, feature_shape = self.schedule[level + 1]
            self.prune()  # what the coarse grid emptied is not marched at the finer one
            self.field.resize(density_shape, feature_shape)
            self.optimizer = self._make_optimizer(self.optimizer)
            log.info(
                "grids upsampled to %s / %s at step %d",
                density_shape,
                feature_shape,
                self.iteration,
            )

    def _set_lr(self) -> None:
        s = self.settings
        done = self.progress()
        decay = 0.1**done
        warm = self.iteration >= s.pose_warmup
        for i, (group, base) in enumerate(
            zip(self.optimizer.param_groups, self.base_lrs, strict=True)
        ):
            frozen = i == 2 and not warm
            group["lr"] = 0.0 if frozen else base * decay

    def step(self) -> float:
        """One gradient step on a random ray batch; returns the photometric MSE."""
        s = self.settings
        self._maybe_upsample()
        self._set_lr()
        idx = torch.randint(
            len(self.pool.view), (s.batch_rays,), generator=self.gen, device=self.device
        )
        loss, mse = _batch_loss(
            self.field, self.poses, self.pool, self.dirs, idx, settings=s, gen=self.gen
        )
        if s.tv_weight > 0:
            loss = loss + s.tv_weight * self.field.total_variation()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.optimizer.step()
        self.iteration += 1
        return float(mse.detach())

    def prune(self) -> int:
        """Drop hull voxels the field has left empty (faster marching); returns voxels kept."""
        with torch.no_grad():
            opacity = 1.0 - torch.exp(-functional.softplus(self.field.density))
            busy = functional.max_pool3d((opacity > _PRUNE_OPACITY).float(), 3, stride=1, padding=1)
            busy = functional.interpolate(
                busy, size=tuple(self.field.occupancy.shape), mode="nearest"
            )
            self.field.set_occupancy(self.field.occupancy & (busy[0, 0] > 0))
        return int(self.field.occupancy.sum())

    def _read_probe(self) -> None:
        """Read the probe at each of its marks that training has reached since the last."""
        if self.probe is None:
            return
        read, marks = self.probe
        done = self.progress()
        for mark in marks:
            if mark <= done and mark not in self.readings:
                with torch.no_grad():
                    self.readings[mark] = float(read(self.field))

    def state(self) -> dict[str, Any]:
        """Everything needed to resume."""
        return {
            "format": CHECKPOINT_FORMAT,
            "settings": self.settings.model_dump(),
            "iteration": self.iteration,
            "seconds": self.seconds,
            "field": self.field.state_dict(),
            "poses": self.poses.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.gen.get_state(),
            "readings": dict(self.readings),
        }

    def save_checkpoint(self, path: Path) -> None:
        """Write a checkpoint atomically."""
        with atomic.atomic_path(path) as tmp:
            torch.save(self.state(), tmp)

    def load_checkpoint(self, path: Path) -> bool:
        """Resume from `path` when it exists and was made with the same settings."""
        if not path.exists():
            return False
        state = torch.load(path, map_location=self.device, weights_only=False)
        if (
            state.get("format") != CHECKPOINT_FORMAT
            or state["settings"] != self.settings.model_dump()
        ):
            log.info("checkpoint %s is from other settings; starting afresh", path)
            return False
        fs = state["field"]
        self.field.resize(tuple(fs["density"].shape[2:]), tuple(fs["features"].shape[2:]))
        self.field.load_state_dict(fs)
        self.poses.load_state_dict(state["poses"])
        self.optimizer = self._make_optimizer(None)
        self.optimizer.load_state_dict(state["optimizer"])
        self.gen.set_state(state["generator"])
        self.iteration = int(state["iteration"])
        self.seconds = float(state["seconds"])
        self.readings = dict(state.get("readings", {}))
        log.info("resumed from %s at iteration %d", path, self.iteration)
        return True

    def fit(self, checkpoint: Path | None, track: Track | None = None) -> None:
        """Train until `iterations` (or the opt-in `max_seconds`, with a warning),
        checkpointing on the way."""
        s = self.settings
        if checkpoint is not None:
            self.load_checkpoint(checkpoint)
        steps: Iterable[int] = range(self.iteration, s.iterations)
        if track is not None:
            steps = track(steps, s.iterations - self.iteration)
        mse = float("nan")
        for _ in steps:
            t0 = time.perf_counter()
            mse = self.step()
            self.seconds += time.perf_counter() - t0
            if s.prune_every > 0 and self.iteration % s.prune_every == 0:
                log.info("pruned hull to %d voxels", self.prune())
            if self.iteration % 100 == 0:
                log.info(
                    "iteration %d: psnr(batch) %.2f dB, %.1f it/s",
                    self.iteration,
                    -10 * np.log10(max(mse, 1e-10)),
                    self.iteration / max(self.seconds, 1e-9),
                )
            self._read_probe()
            if checkpoint is not None and self.iteration % s.checkpoint_every == 0:
                self.save_checkpoint(checkpoint)
            if s.max_seconds > 0 and self.seconds >= s.max_seconds:
                log.warning(
                    "nerf: the time cap of %.0f s stopped training at iteration %d of %d: "
                    "the field now depends on this machine's speed and load",
                    s.max_seconds,
                    self.iteration,
                    s.iterations,
                )
                break
        self.prune()


def _resolution_schedule(
    fld: RadianceField, settings: NerfSettings
) -> list[tuple[float, tuple[int, int, int], tuple[int, int, int]]]:
    """(progress, density shape, feature shape): where each resolution of the grids starts."""
    extent = tuple(float(e) for e in (fld.box_max - fld.box_min))
    ext3 = (extent[0], extent[1], extent[2])
    marks = [0.0, *settings.upsample_at]
    out = []
    for k, at in enumerate(marks):
        scale = min(1.0, settings.coarse_scale * 2**k) if k < len(marks) - 1 else 1.0
        d = grid_shape(ext3, max(8, round(settings.density_res * scale)))
        f = grid_shape(ext3, max(8, round(settings.feature_res * scale)))
        out.append((at, (d[2], d[1], d[0]), (f[2], f[1], f[0])))
    return out


def align_heldout(
    fld: RadianceField,
    trained: PoseModel,
    held: Views,
    settings: NerfSettings,
    device: torch.device,
) -> Poses:
    """Held-out poses aligned photometrically to the frozen field (in the trained mode);
    `settings` as the trainer resolved them (`Trainer.settings`: the ring of training)."""
    model = make_pose_model(trained.mode, held.poses).to(device)
    if isinstance(model, PlanePoses) and isinstance(trained, PlanePoses):
        model.share_from(trained)
    params = [p for p in model.parameters() if p.requires_grad]
    if not params or settings.test_pose_iterations <= 0:
        return model.poses()
    pool = ray_pool(held, device, settings.mask_band_px)
    dirs = camera_dirs(held.camera).to(device)
    gen = torch.Generator(device=device).manual_seed(settings.seed + 1)
    opt = torch.optim.Adam(params, lr=settings.lr_pose)
    fld.requires_grad_(False)
    for _ in range(settings.test_pose_iterations):
        idx = torch.randint(len(pool.view), (settings.batch_rays,), generator=gen, device=device)
        loss, _ = _batch_loss(fld, model, pool, dirs, idx, settings=settings, gen=gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
    fld.requires_grad_(True)
    return model.poses()


def evaluate(
    fld: RadianceField, held: Views, poses: Poses, count: int
) -> tuple[dict[str, float], list[tuple[int, npt.NDArray[np.float32], npt.NDArray[np.float32]]]]:
    """Mean PSNR/SSIM of `count` held-out views (spread evenly) against the masked truth."""
    if len(held.frames) == 0 or count <= 0:
        return {}, []
    pick = np.unique(np.linspace(0, len(held.frames) - 1, min(count, len(held.frames))).round())
    rows: list[dict[str, float]] = []
    previews = []
    for i in pick.astype(int):
        rgb, _ = render_view(fld, held.camera, poses[i])
        truth = held.images[i].astype(np.float32) / 255.0 * held.masks[i][:, :, None]
        rows.append(view_metrics(rgb, truth, held.masks[i]))
        previews.append((held.frames[i], truth, rgb))
    keys = sorted({k for r in rows for k in r})
    return {k: float(np.mean([r[k] for r in rows if k in r])) for k in keys}, previews


def train_field(
    views: Views,
    settings: NerfSettings,
    *,
    checkpoint: Path | None = None,
    track: Track | None = None,
    device: torch.device | None = None,
    heldout: Views | None = None,
    anchor_frame: int | None = None,
    probe: Probe | None = None,
) -> TrainResult:
    """Train the field on `views`, refine their poses, and measure held-out quality.

    Every `holdout_every`-th view is held out, unless `heldout` gives the held-out views
    (then all of `views` train). `checkpoint` (a file path) makes the training resumable;
    `track` wraps the step loop (a progress bar). `anchor_frame` (the capture's
    `facing_camera_frame`) is the frame whose heading refinement keeps (the nearest
    training view's). `probe` reads the field as it trains, into `TrainResult.readings`.
    Returns refined poses for every view (held-out ones aligned)."""
    dev = device if device is not None else default_device()
    torch.manual_seed(settings.seed)
    held: Views | None = heldout
    if heldout is None:
        train_idx, held_idx = split_views(len(views.frames), settings.holdout_every)
        train = views.subset(train_idx)
        held = views.subset(held_idx) if len(held_idx) else None
    else:
        train = views
    trainer = Trainer(train, settings, dev, anchor_frame, probe)
    trainer.fit(checkpoint, track)
    fld = trainer.field
    fld.eval()
    poses = {f: T for f, T in zip(train.frames, trainer.poses.poses(), strict=True)}
    t0 = time.perf_counter()
    scores: dict[str, float] = {}
    previews: list[tuple[int, npt.NDArray[np.float32], npt.NDArray[np.float32]]] = []
    if held is not None:
        held_poses = align_heldout(fld, trainer.poses, held, trainer.settings, dev)
        poses.update({f: T for f, T in zip(held.frames, held_poses, strict=True)})
        scores, previews = evaluate(fld, held, held_poses, settings.eval_frames)
    held_frames = list(held.frames) if held is not None else []
    metrics: dict[str, Any] = dict(scores)
    metrics.update(
        {
            "iterations": trainer.iteration,
            "train_seconds": round(trainer.seconds, 2),
            "iterations_per_s": round(trainer.iteration / max(trainer.seconds, 1e-9), 2),
            "eval_seconds": round(time.perf_counter() - t0, 2),
            "train_views": len(train.frames),
            "heldout_views": len(held_frames),
            "train_rays": len(trainer.pool.view),
            "mask_band_px": trainer.settings.mask_band_px,
            "hull_voxels": int(fld.occupancy.sum()),
            "refine": settings.refine,
            "device": str(dev),
        }
    )
    log.info("field trained: %s", metrics)
    return TrainResult(
        fld, dict(sorted(poses.items())), metrics, held_frames, previews, trainer.readings
    )
