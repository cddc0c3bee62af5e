"""The trained field on disk (`DIR/field/field.pt`): load it back to render anywhere."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch

from nerfoot import atomic
from nerfoot.errors import InputError
from nerfoot.formats.poses import read_poses, write_poses
from nerfoot.geometry.types import Mat4
from trainer.nerf.config import NerfSettings
from trainer.nerf.field import RadianceField
from trainer.pipeline.threads import cpu_threads

if TYPE_CHECKING:
    from trainer.nerf.train import TrainResult

FIELD_FILE = "field.pt"
POSES_FILE = "poses.json"
METRICS_FILE = "metrics.json"
FORMAT = "nerfoot-field/1"


def new_field(
    box_min: torch.Tensor, box_max: torch.Tensor, settings: NerfSettings
) -> RadianceField:
    """An untrained field over a box, shaped by `settings`."""
    return RadianceField(
        box_min,
        box_max,
        density_res=settings.density_res,
        feature_res=settings.feature_res,
        feature_dim=settings.feature_dim,
        hidden=settings.hidden,
        init_opacity=settings.init_opacity,
        step_ratio=settings.step_ratio,
    )


def save_field(folder: Path, field: RadianceField, settings: NerfSettings) -> Path:
    """Write the field (weights, box, hull, settings) atomically into `folder`."""
    target = folder / FIELD_FILE
    payload: dict[str, Any] = {
        "format": FORMAT,
        "settings": settings.model_dump(),
        "state": {k: v.detach().cpu() for k, v in field.state_dict().items()},
    }
    with atomic.atomic_path(target) as tmp:
        torch.save(payload, tmp)
    return target


def load_field(folder: str | Path, device: str | torch.device | None = None) -> RadianceField:
    """Load a trained field from a work folder's `field/` (or the work folder itself)."""
    folder = Path(folder)
    path = folder / FIELD_FILE if (folder / FIELD_FILE).exists() else folder / "field" / FIELD_FILE
    if not path.exists():
        raise InputError("no trained field here (run `nerfoot train --until nerf`)", path=folder)
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError(f"not a {FORMAT} file", path=path, field="format")
    settings = NerfSettings.model_validate(payload["settings"])
    state = payload["state"]
    field = new_field(state["box_min"], state["box_max"], settings)
    field.density = torch.nn.Parameter(torch.empty_like(state["density"]))
    field.features = torch.nn.Parameter(torch.empty_like(state["features"]))
    field.occupancy = torch.empty_like(state["occupancy"])
    field.load_state_dict(state)
    field.set_occupancy(state["occupancy"])
    field.requires_grad_(False)
    dev = torch.device(device) if device is not None else default_device()
    return field.to(dev).eval()


def set_threads() -> int:
    """Set torch's CPU threads from NERFOOT_THREADS (default 2, a gateway laptop's cores).

    On a machine shared with other busy processes use 1: two OpenMP threads then wait on
    each other far longer than one computes (a 12x slowdown was measured under load 8).
    """
    threads = cpu_threads()
    torch.set_num_threads(threads)
    return threads


def default_device() -> torch.device:
    """The GPU when there is one, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def save_result(folder: Path, result: TrainResult, settings: NerfSettings) -> None:
    """Write a training result into a field folder: field, refined poses, metrics, previews."""
    folder.mkdir(parents=True, exist_ok=True)
    save_field(folder, result.field, settings)
    write_poses(folder / POSES_FILE, result.poses)
    atomic.write_json(folder / METRICS_FILE, {**result.metrics, "heldout_frames": result.heldout})
    for frame, truth, render in result.previews:
        pair = np.concatenate([truth, render], axis=1)
        img = cv2.cvtColor((np.clip(pair, 0, 1) * 255).round().astype(np.uint8), cv2.COLOR_RGB2BGR)
        ok, png = cv2.imencode(".png", img)
        if ok:
            atomic.write_bytes(folder / f"heldout_{frame:06d}.png", png.tobytes())


def load_refined_poses(folder: str | Path) -> dict[int, Mat4]:
    """The refined poses a field folder holds (or a work folder's `field/`)."""
    folder = Path(folder)
    path = folder / POSES_FILE if (folder / FIELD_FILE).exists() else folder / "field" / POSES_FILE
    return read_poses(path)
