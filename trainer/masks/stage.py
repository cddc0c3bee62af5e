"""Stage masks: `DIR/masks/000000.png` per frame, 255 = robot."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np

from trainer.masks.backends import make_backend
from trainer.masks.boxes import complete_boxes
from trainer.masks.temporal import repair_outliers
from trainer.pipeline.stage import Metrics, Stage, StageContext

MASK_NAME = "{:06d}.png"
BACKEND_ENV = "NERFOOT_MASKS_BACKEND"
SAM_CHECKPOINT_ENV = "NERFOOT_SAM_CHECKPOINT"


class MasksStage(Stage):
    """A robot silhouette for every frame, seeded by the boxes (missing boxes interpolated).

    The backend is `classic` unless NERFOOT_MASKS_BACKEND names another, or
    NERFOOT_SAM_CHECKPOINT points at a SAM checkpoint file (then `sam`).
    """

    name = "masks"
    capture_inputs = ("video", "boxes")
    outputs = ("masks",)
    version = 9
    profiles: ClassVar = {
        "quick": {"backend": "classic", "options": {"grabcut_iters": 2, "passes": 2}},
        "full": {"backend": "classic", "options": {"grabcut_iters": 4, "passes": 3}},
    }

    def settings(self, profile: str) -> dict[str, Any]:
        """The profile's settings, with the backend chosen by the environment if set."""
        settings = super().settings(profile)
        checkpoint = os.environ.get(SAM_CHECKPOINT_ENV)
        backend = os.environ.get(BACKEND_ENV) or ("sam" if checkpoint else settings["backend"])
        if backend != settings["backend"]:
            options: dict[str, Any] = {}
            if backend == "sam":
                options["checkpoint"] = checkpoint
                if checkpoint and Path(checkpoint).is_file():
                    stat = Path(checkpoint).stat()
                    settings["checkpoint_id"] = [stat.st_size, stat.st_mtime_ns]
            settings.update(backend=backend, options=options)
        return settings

    def run(self, ctx: StageContext) -> Metrics:
        """Segment every frame and write the masks folder atomically."""
        capture = ctx.capture
        backend = make_backend(ctx.settings["backend"], dict(ctx.settings["options"]))
        boxes, given = complete_boxes(capture.boxes, capture.frame_count)
        missing = int((~given).sum())
        if missing:
            ctx.note(f"{missing} of {capture.frame_count} frames have no box: interpolated")
        frames = capture.load_frames()
        masks = backend.segment(frames, boxes, ctx.progress)
        masks, repaired = repair_outliers(masks)
        if repaired:
            ctx.note(f"temporal consistency repaired frames {repaired}")
        with ctx.output_dir("masks") as tmp:
            for i, mask in enumerate(masks):
                cv2.imwrite(str(tmp / MASK_NAME.format(i)), mask.astype(np.uint8) * 255)
        area = masks.reshape(len(masks), -1).mean(axis=1)
        return {
            "backend": backend.name,
            "frames": len(masks),
            "boxes_missing": missing,
            "repaired_frames": len(repaired),
            "empty_frames": int((area == 0).sum()),
            "mask_area_frac_mean": round(float(area.mean()), 5),
        }
