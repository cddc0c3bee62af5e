"""Stage nerf: a compact radiance field of the robot, trained on CPU in minutes.

The API other stages use (stable):
- `load_field(dir)`: a trained field from a work folder (or its `field/` folder);
- `render_view(field, camera, T_cam_robot) -> (rgb (H, W, 3), alpha (H, W))`: the robot
  alone, on black, float32 in [0, 1], for any `nerfoot.geometry.Camera` and pose in the
  robot frame of the work folder's poses;
- `load_refined_poses(dir)`: {frame: T_cam_robot} after joint refinement;
- `train_field(views, settings)`: training from (frames, masks, poses, camera) in memory.

Names are imported on first use, so `trainer.nerf.plane` (numpy only) loads without torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from trainer.nerf.camera_view import render_view
    from trainer.nerf.config import NerfSettings
    from trainer.nerf.field import RadianceField
    from trainer.nerf.store import load_field, load_refined_poses
    from trainer.nerf.train import TrainResult, train_field
    from trainer.nerf.training_views import Views

_EXPORTS = {
    "NerfSettings": "trainer.nerf.config",
    "RadianceField": "trainer.nerf.field",
    "TrainResult": "trainer.nerf.train",
    "Views": "trainer.nerf.training_views",
    "load_field": "trainer.nerf.store",
    "load_refined_poses": "trainer.nerf.store",
    "render_view": "trainer.nerf.camera_view",
    "train_field": "trainer.nerf.train",
}

__all__ = [
    "NerfSettings",
    "RadianceField",
    "TrainResult",
    "Views",
    "load_field",
    "load_refined_poses",
    "render_view",
    "train_field",
]


def __getattr__(name: str) -> Any:
    """Import an exported name lazily (torch loads only when a field is used)."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
