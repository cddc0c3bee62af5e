"""Stage nerf of `nerfoot train`: the radiance field of the robot, with refined poses.

Writes `DIR/field/`: `field.pt` (the field, see `trainer.nerf.load_field`), `poses.json`
(every frame's refined T_cam_robot, same robot frame as `DIR/poses.json`),
`metrics.json` (held-out PSNR/SSIM, timings) and `heldout_*.png` (truth | render).
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field

from trainer.nerf.config import NerfSettings
from trainer.nerf.floor import contact_and_bound, stand_on_floor
from trainer.nerf.inputs import load_views
from trainer.nerf.store import save_result, set_threads
from trainer.nerf.train import recentre, train_field
from trainer.nerf.training_views import Views
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Metrics, Stage, StageContext
from trainer.poses.scene_lines import PIN_SIGMA_DEG, scene_floor

FIELD_DIR = "field"
CHECKPOINT = "checkpoint.pt"
POSES_TILT_SIGMA_DEG = 0.5
"""Stage poses' floor normal as the scene lines' prior (0.02-0.42 deg off, docs/poses.md)."""


class NerfStageSettings(Settings):
    """Stage nerf's settings: the field and its training, and how many views it trains on."""

    field: NerfSettings = Field(
        default_factory=NerfSettings, description="The field and its training."
    )
    max_views: int = Field(
        default=0,
        description="Posed frames loaded for training, evenly spread over them (0: all).",
    )


PROFILES = {
    # The default's 1500 steps (`NerfSettings.iterations`: about 5 minutes on 2 CPU cores),
    # the grids doubling at 3 % and 10 % of them, not at 8 % and 20 %: what the coarse grids
    # empty is pruned before the finer ones train, and with the later marks the tyres'
    # corners and the rear edge did not come back (the demo capture's footprint IoU
    # 0.91-0.92 against 0.949; docs/lab/2026-12-24-nerf-sessions.md, "The quick profile's
    # resolution schedule"; counted in steps: docs/lab/2026-12-24-budgets.md).
    "quick": NerfStageSettings(field=NerfSettings(upsample_at=(0.03, 0.1)), max_views=200),
    "full": NerfStageSettings(
        field=NerfSettings(density_res=160, feature_res=80, iterations=12000, eval_frames=16)
    ),
}
"""Stage nerf's settings per `nerfoot train --profile`."""


class NerfStage(Stage[NerfStageSettings]):
    """Train the field on the masked frames at the poses of stage poses, refining them."""

    name = "nerf"
    needs = ("masks", "poses")
    capture_inputs = ("camera", "video", "scale", "facing_camera_frame")
    outputs = (FIELD_DIR,)
    version = 15
    settings_model = NerfStageSettings
    profiles = PROFILES

    def run(self, ctx: StageContext[NerfStageSettings]) -> Metrics:
        """Load views, train (resuming from the scratch checkpoint), write `field/`."""
        settings = ctx.settings.field
        set_threads()
        views = load_views(ctx.capture, ctx.work, ctx.settings.max_views)
        ctx.note(f"nerf: {len(views.frames)} posed views, refine={settings.refine}")
        if settings.refine == "plane":
            settings = settings.model_copy(update={"held_tilt": _held_tilt(ctx, views)})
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
        stack = np.stack([result.poses[f] for f in frames])
        # Stage poses stood the robot on its own field's contact; this field's is trusted
        # within the same bound: a demo's field held a sheet of haze at the hull's bottom, 6.0
        # cm under that floor (docs/lab/2026-12-24-nerf-sessions.md, the `make demo` of 104f7fc).
        z_contact, bound = contact_and_bound(result.field, stack, ctx.capture.camera.fy)
        if abs(z_contact) > bound:
            ctx.note(
                f"nerf: the field touches {z_contact:+.3f} m from the poses' floor (bound "
                f"{bound:.3f} m): the poses' floor is kept"
            )
            z_contact = 0.0
        moved, figures = stand_on_floor(
            result.field,
            stack,
            np.stack([result.poses[f] for f in trained]),
            ctx.capture.camera_height_m,
            z_contact=z_contact,
        )
        result.poses = dict(zip(frames, moved, strict=True))
        result.metrics.update(figures)
        with ctx.output_dir(FIELD_DIR) as tmp:
            save_result(tmp, result, settings)
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in result.metrics.items()}


def _held_tilt(
    ctx: StageContext[NerfStageSettings], views: Views
) -> tuple[tuple[float, float, float], ...]:
    """The directions in which the scene's lines pin the floor normal (stage poses holds it
    there too, `trainer.poses.scene_lines`): the field's plane refinement keeps it."""
    grey = np.stack([cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in views.images])
    up = views.poses[0][:3, 2]
    found = scene_floor(grey, views.masks, views.camera, up, POSES_TILT_SIGMA_DEG)
    if found is None or not len(found.pinned):
        return ()
    off = np.degrees(np.abs(found.pinned @ (found.up - up))).max()
    if off > PIN_SIGMA_DEG:
        ctx.note(f"nerf: the poses' floor normal is {off:.2f} deg off the scene lines'; not held")
        return ()
    ctx.note(f"nerf: the floor normal is held in {len(found.pinned)} of 2 directions (scene lines)")
    return tuple((float(x), float(y), float(z)) for x, y, z in found.pinned)
