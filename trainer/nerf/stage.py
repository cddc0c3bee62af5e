"""Stage nerf of `nerfoot train`: the radiance field of the robot, with refined poses.

Writes `DIR/field/`: `field.pt` (the field, see `trainer.nerf.load_field`), `poses.json`
(every frame's refined T_cam_robot, same robot frame as `DIR/poses.json`),
`metrics.json` (held-out PSNR/SSIM, timings) and `heldout_*.png` (truth | render).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from trainer.nerf.config import PROFILES, NerfSettings
from trainer.nerf.floor import stand_on_floor
from trainer.nerf.inputs import load_views
from trainer.nerf.store import save_result, set_threads
from trainer.nerf.train import recentre, train_field
from trainer.pipeline.stage import Metrics, Stage, StageContext

FIELD_DIR = "field"
CHECKPOINT = "checkpoint.pt"


class NerfStage(Stage):
    """Train the field on the masked frames at the poses of stage poses, refining them."""

    name = "nerf"
    needs = ("masks", "poses")
    capture_inputs = ("camera", "video", "scale", "facing_camera_frame")
    outputs = (FIELD_DIR,)
    version = 10
    profiles: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        name: {**NerfSettings().to_dict(), **over, "max_views": 0 if name == "full" else 200}
        for name, over in PROFILES.items()
    }

    def run(self, ctx: StageContext) -> Metrics:
        """Load views, train (resuming from the scratch checkpoint), write `field/`."""
        values: dict[str, Any] = dict(ctx.settings)
        max_views = int(values.pop("max_views", 0))
        settings = NerfSettings.from_dict(values)
        set_threads()
        views = load_views(ctx.capture, ctx.work, max_views)
        ctx.note(f"nerf: {len(views.frames)} posed views, refine={settings.refine}")
        result = train_field(
            views,
            settings,
            checkpoint=ctx.scratch / CHECKPOINT,
            track=lambda steps, total: ctx.progress.track(steps, total, "training"),
            anchor_frame=ctx.capture.facing_camera_frame,
        )
        trained = [f for f in result.poses if f not in set(result.heldout)]
        recentre(result, trained)
        frames = list(result.poses)
        moved, figures = stand_on_floor(
            result.field,
            np.stack([result.poses[f] for f in frames]),
            np.stack([result.poses[f] for f in trained]),
            ctx.capture.camera_height_m,
        )
        result.poses = dict(zip(frames, moved, strict=True))
        result.metrics.update(figures)
        with ctx.output_dir(FIELD_DIR) as tmp:
            save_result(tmp, result, settings)
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in result.metrics.items()}
