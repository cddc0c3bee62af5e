"""Stage masks: `DIR/masks/000000.png` per frame, 255 = robot."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from pydantic import Field

from trainer.masks.backends import make_backend
from trainer.masks.boxes import complete_boxes
from trainer.masks.classic import ClassicOptions
from trainer.masks.sam import SamOptions
from trainer.masks.temporal import repair_outliers
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Metrics, Stage, StageContext, merged

MASK_NAME = "{:06d}.png"
BACKEND_ENV = "NERFOOT_MASKS_BACKEND"
SAM_CHECKPOINT_ENV = "NERFOOT_SAM_CHECKPOINT"


class MasksSettings(Settings):
    """Stage masks' settings: the backend and each backend's options."""

    backend: Literal["classic", "sam"] = Field(
        default="classic",
        description="Mask backend (NERFOOT_MASKS_BACKEND or NERFOOT_SAM_CHECKPOINT choose it).",
    )
    classic: ClassicOptions = Field(
        default_factory=ClassicOptions, description="The classic backend's options."
    )
    sam: SamOptions = Field(default_factory=SamOptions, description="The sam backend's options.")
    checkpoint_id: tuple[int, int] | None = Field(
        default=None,
        description="Size and mtime (ns) of the SAM checkpoint file: a new file runs it again.",
    )


PROFILES = {
    "quick": MasksSettings(classic=ClassicOptions(grabcut_iters=2, passes=2)),
    "full": MasksSettings(classic=ClassicOptions(grabcut_iters=4, passes=3)),
}
"""Stage masks' settings per `nerfoot train --profile`."""


class MasksStage(Stage[MasksSettings]):
    """A robot silhouette for every frame, seeded by the boxes (missing boxes interpolated).

    The backend is `classic` unless NERFOOT_MASKS_BACKEND names another, or
    NERFOOT_SAM_CHECKPOINT points at a SAM checkpoint file (then `sam`).
    """

    name = "masks"
    capture_inputs = ("video", "boxes")
    outputs = ("masks",)
    version = 9
    settings_model = MasksSettings
    profiles = PROFILES

    def settings(self, profile: str, override: Mapping[str, Any] | None = None) -> MasksSettings:
        """The profile's settings, with the backend chosen by the environment if set."""
        checkpoint = os.environ.get(SAM_CHECKPOINT_ENV)
        backend = os.environ.get(BACKEND_ENV) or ("sam" if checkpoint else None)
        chosen: dict[str, Any] = {} if backend is None else {"backend": backend}
        if backend == "sam":
            chosen["sam"] = {"checkpoint": checkpoint}
            if checkpoint and Path(checkpoint).is_file():
                stat = Path(checkpoint).stat()
                chosen["checkpoint_id"] = (stat.st_size, stat.st_mtime_ns)
        return super().settings(profile, merged(chosen, override or {}))

    def run(self, ctx: StageContext[MasksSettings]) -> Metrics:
        """Segment every frame and write the masks folder atomically."""
        capture = ctx.capture
        s = ctx.settings
        backend = make_backend(s.backend, s.classic if s.backend == "classic" else s.sam)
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
