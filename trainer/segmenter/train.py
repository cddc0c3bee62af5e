"""Training of the segmenter on stage dataset's images (CPU, or a GPU when present).

Loss: per-pixel binary cross-entropy plus soft Dice on the logits resized bilinearly to
the input size (exactly what a consumer does before thresholding), and the squared error
of the heading's (cos, sin). Validation on the held-out synthetic images after every
epoch; the best epoch by validation CCR is kept.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from pydantic import Field
from torch import Tensor
from torch.nn import functional as F  # noqa: N812 (the usual alias)

from trainer.dataset.store import LoadedDataset
from trainer.pipeline.settings import Settings
from trainer.segmenter.model import ModelConfig, Segmenter

log = logging.getLogger(__name__)


class TrainSettings(Settings):
    """Optimisation settings (stage segmenter's `train`)."""

    epochs: int = Field(default=12, description="passes over the training images")
    batch: int = Field(default=32, description="images per gradient step")
    lr: float = Field(default=3e-3, description="peak AdamW learning rate (`learning_rate`)")
    weight_decay: float = Field(default=1e-4, description="AdamW weight decay")
    heading_weight: float = Field(
        default=0.3, description="weight of the heading loss against the footprint's"
    )
    max_minutes: float = Field(
        default=0.0,
        ge=0.0,
        description=(
            "opt-in wall-time cap: training stops after the epoch that passes it, with a "
            "warning, and the network then depends on the machine's speed and load; 0 (the "
            "default): no cap, the same dataset and seed give the same network"
        ),
    )
    threads: int = Field(default=2, description="torch CPU threads")
    seed: int = Field(default=0, description="random seed of initialisation, order and crops")
    crop: float = Field(
        default=0.5,
        description=(
            "training crops are this fraction of the input's width and height (1 = whole images): "
            "a fully convolutional network learns the same from crops, several times faster"
        ),
    )
    robot_crops: float = Field(
        default=0.8,
        description=(
            "fraction of crops placed around the robot (the others anywhere: background too)"
        ),
    )


def device() -> torch.device:
    """A CUDA device when present, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def normalise(images: Tensor, cfg: ModelConfig) -> Tensor:
    """uint8 images [N, H, W, 3] to the network's normalised float input [N, 3, H, W]."""
    x = images.permute(0, 3, 1, 2).float() / 255.0
    mean = torch.tensor(cfg.mean, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(cfg.std, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def losses(
    logits: Tensor, heading: Tensor, masks: Tensor, target_heading: Tensor, heading_weight: float
) -> tuple[Tensor, dict[str, float]]:
    """Total loss and its parts for a batch (masks soft, [N, H, W] in [0, 1])."""
    up = F.interpolate(logits, size=masks.shape[-2:], mode="bilinear", align_corners=False)[:, 0]
    bce = F.binary_cross_entropy_with_logits(up, masks)
    p = torch.sigmoid(up)
    inter = (p * masks).sum(dim=(1, 2))
    dice = 1.0 - ((2 * inter + 1.0) / (p.sum(dim=(1, 2)) + masks.sum(dim=(1, 2)) + 1.0)).mean()
    head = F.mse_loss(heading, target_heading)
    total = bce + dice + heading_weight * head
    return total, {"bce": bce.item(), "dice": dice.item(), "heading": head.item()}


def _crops(
    data: LoadedDataset,
    idx: npt.NDArray[np.int64],
    size: tuple[int, int],
    robot_fraction: float,
    rng: np.random.Generator,
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
    """Crops (w, h) of the images and masks `idx`: most contain the robot somewhere
    (its footprint centre uniformly inside the crop), the rest are anywhere."""
    w, h = size
    H, W = data.masks.shape[1:]
    images = np.empty((len(idx), h, w, 3), np.uint8)
    masks = np.empty((len(idx), h, w), np.uint8)
    for k, i in enumerate(idx):
        ys, xs = np.nonzero(data.masks[i] > 127)
        if len(xs) and rng.random() < robot_fraction:
            cx, cy = int(xs.mean()), int(ys.mean())
            x0 = int(np.clip(cx - rng.integers(w // 8, w - w // 8), 0, W - w))
            y0 = int(np.clip(cy - rng.integers(h // 8, h - h // 8), 0, H - h))
        else:
            x0, y0 = int(rng.integers(0, W - w + 1)), int(rng.integers(0, H - h + 1))
        images[k] = data.images[i, y0 : y0 + h, x0 : x0 + w]
        masks[k] = data.masks[i, y0 : y0 + h, x0 : x0 + w]
    return images, masks


def _tensors(
    images: npt.NDArray[np.uint8],
    masks: npt.NDArray[np.uint8],
    angles: npt.NDArray[np.float32],
    cfg: ModelConfig,
    dev: torch.device,
    *,
    flip: bool,
) -> tuple[Tensor, Tensor, Tensor]:
    """Network input, soft mask targets and (cos, sin) targets of a batch."""
    img = torch.from_numpy(images).to(dev)
    m = torch.from_numpy(masks).to(dev).float() / 255.0
    ang = torch.from_numpy(angles).to(dev)
    if flip:  # mirrored images: the mirrored robot's heading is the negated angle
        f = torch.rand(len(ang), device=dev) < 0.5
        img = torch.where(f.view(-1, 1, 1, 1), img.flip(2), img)
        m = torch.where(f.view(-1, 1, 1), m.flip(2), m)
        ang = torch.where(f, -ang, ang)
    return normalise(img, cfg), m, torch.stack([torch.cos(ang), torch.sin(ang)], dim=1)


def _batch(
    data: LoadedDataset, idx: npt.NDArray[np.int64], cfg: ModelConfig, dev: torch.device, flip: bool
) -> tuple[Tensor, Tensor, Tensor]:
    return _tensors(data.images[idx], data.masks[idx], data.headings[idx], cfg, dev, flip=flip)


def evaluate(
    model: Segmenter, data: LoadedDataset, idx: npt.NDArray[np.int64], batch: int = 64
) -> dict[str, float]:
    """Mean CCR (threshold 0.5) and median heading error (degrees) over items `idx`."""
    dev = next(model.parameters()).device
    model.eval()
    ccrs, errs = [], []
    with torch.no_grad():
        for start in range(0, len(idx), batch):
            b = idx[start : start + batch]
            x, masks, target = _batch(data, b, model.config, dev, flip=False)
            logits, heading = model(x)
            up = F.interpolate(logits, size=masks.shape[-2:], mode="bilinear", align_corners=False)
            pred = (up[:, 0] > 0).float()
            truth = (masks > 0.5).float()
            inter = (pred * truth).sum(dim=(1, 2))
            denom = torch.sqrt(pred.sum(dim=(1, 2)) * truth.sum(dim=(1, 2)))
            ccrs.append(torch.where(denom > 0, inter / denom.clamp(min=1e-9), 0.0).cpu())
            a = torch.atan2(heading[:, 1], heading[:, 0]) - torch.atan2(target[:, 1], target[:, 0])
            errs.append(torch.rad2deg(torch.atan2(torch.sin(a), torch.cos(a)).abs()).cpu())
    ccr = torch.cat(ccrs) if ccrs else torch.zeros(0)
    err = torch.cat(errs) if errs else torch.zeros(0)
    return {
        "ccr_mean": float(ccr.mean()) if len(ccr) else 0.0,
        "heading_err_deg_median": float(err.median()) if len(err) else 0.0,
    }


WARMUP = 0.1
"""Fraction of training spent warming the learning rate up."""


def learning_rate(peak: float, progress: float) -> float:
    """Linear warm-up then cosine decay over `progress` in [0, 1], the fraction of the
    training steps done (the one-cycle recipe)."""
    p = min(max(progress, 0.0), 1.0)
    if p < WARMUP:
        return peak * (0.1 + 0.9 * p / WARMUP)
    return peak * (0.02 + 0.98 * 0.5 * (1.0 + math.cos(math.pi * (p - WARMUP) / (1.0 - WARMUP))))


def _crop_size(cfg: ModelConfig, settings: TrainSettings) -> tuple[int, int] | None:
    """(w, h) of the training crops, rounded down to multiples of 16; None: whole images."""
    if settings.crop < 1.0:
        return (
            max(16, int(cfg.width * settings.crop) // 16 * 16),
            max(16, int(cfg.height * settings.crop) // 16 * 16),
        )
    return None


def _set_lr(opt: torch.optim.Optimizer, lr: float) -> None:
    """Set the learning rate of every parameter group (the schedule is run by hand)."""
    for group in opt.param_groups:
        group["lr"] = lr


@dataclass(frozen=True)
class _Run:
    """What every training step uses: data, model, optimiser, draws and the schedule."""

    data: LoadedDataset
    cfg: ModelConfig
    settings: TrainSettings
    dev: torch.device
    model: Segmenter
    opt: torch.optim.Optimizer
    rng: np.random.Generator
    crop_size: tuple[int, int] | None
    steps_per_epoch: int
    total_steps: int
    t0: float
    """`time.perf_counter()` when training started"""

    def progress(self, step: int) -> float:
        """The fraction of the training steps done: the schedule never reads the clock."""
        return step / self.total_steps

    def over_cap(self) -> bool:
        """Whether the opt-in wall-time cap (`TrainSettings.max_minutes`) is used up."""
        cap_s = 60.0 * self.settings.max_minutes
        return cap_s > 0 and time.perf_counter() - self.t0 > cap_s


def _training_batch(run: _Run, b: npt.NDArray[np.int64]) -> tuple[Tensor, Tensor, Tensor]:
    """Training tensors of items `b`: random crops when the run crops, randomly mirrored."""
    if run.crop_size is None:
        return _batch(run.data, b, run.cfg, run.dev, flip=True)
    ci, cm = _crops(run.data, b, run.crop_size, run.settings.robot_crops, run.rng)
    return _tensors(ci, cm, run.data.headings[b], run.cfg, run.dev, flip=True)


def _epoch(run: _Run, train_idx: npt.NDArray[np.int64], step: int) -> tuple[dict[str, float], int]:
    """One pass over `train_idx` in a fresh random order: mean loss parts, step reached."""
    run.model.train()
    order = run.rng.permutation(train_idx)
    sums: dict[str, float] = {}
    for start in range(0, len(order), run.settings.batch):
        x, masks, target = _training_batch(run, order[start : start + run.settings.batch])
        logits, heading = run.model(x)
        loss, parts = losses(logits, heading, masks, target, run.settings.heading_weight)
        run.opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        run.opt.step()
        step += 1
        _set_lr(run.opt, learning_rate(run.settings.lr, run.progress(step)))
        for k, v in parts.items():
            sums[k] = sums.get(k, 0.0) + v / run.steps_per_epoch
    return sums, step


def train(
    data: LoadedDataset,
    cfg: ModelConfig,
    settings: TrainSettings,
    track: Callable[[Iterable[int], int], Iterable[int]] = lambda it, n: it,
) -> tuple[Segmenter, list[dict[str, Any]]]:
    """Fit a segmenter; returns the best model (by validation CCR) and per-epoch history."""
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    rng = np.random.default_rng(settings.seed)
    dev = device()
    train_idx = np.flatnonzero(data.split == "train")
    val_idx = np.flatnonzero(data.split == "val")
    if len(train_idx) == 0:
        raise ValueError("the dataset has no training images")
    model = Segmenter(cfg).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    steps_per_epoch = max(1, math.ceil(len(train_idx) / settings.batch))
    history: list[dict[str, Any]] = []
    best: tuple[float, dict[str, Any]] = (-1.0, {})
    step = 0
    _set_lr(opt, learning_rate(settings.lr, 0.0))
    run = _Run(
        data=data,
        cfg=cfg,
        settings=settings,
        dev=dev,
        model=model,
        opt=opt,
        rng=rng,
        crop_size=_crop_size(cfg, settings),
        steps_per_epoch=steps_per_epoch,
        total_steps=settings.epochs * steps_per_epoch,
        t0=time.perf_counter(),
    )
    log.info(
        "training on %s: %d train / %d val images at %dx%d, %d epochs",
        dev,
        len(train_idx),
        len(val_idx),
        cfg.width,
        cfg.height,
        settings.epochs,
    )
    for epoch in track(range(settings.epochs), settings.epochs):
        sums, step = _epoch(run, train_idx, step)
        val = evaluate(model, data, val_idx) if len(val_idx) else {}
        row = {
            "epoch": epoch + 1,
            "seconds": time.perf_counter() - run.t0,
            **sums,
            **{f"val_{k}": v for k, v in val.items()},
        }
        history.append(row)
        log.info("epoch %d: %s", epoch + 1, {k: round(float(v), 4) for k, v in row.items()})
        score = val.get("ccr_mean", -sums.get("dice", 0.0))
        if score > best[0]:
            best = (score, copy.deepcopy(model.state_dict()))
        if run.over_cap():
            log.warning(
                "segmenter: the time cap of %.1f min stopped training after epoch %d of %d: "
                "the network now depends on this machine's speed and load",
                settings.max_minutes,
                epoch + 1,
                settings.epochs,
            )
            break
    model.load_state_dict(best[1])
    return model.cpu().eval(), history
