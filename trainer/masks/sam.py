"""Segment Anything backend: box-prompted SAM, only from a checkpoint file already on disk."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Literal, get_args

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.errors import InputError
from trainer.masks.backends import MaskBackend
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Progress

ModelType = Literal["vit_h", "vit_l", "vit_b"]
MODEL_TYPES: tuple[ModelType, ...] = get_args(ModelType)


class SamOptions(Settings):
    """The sam backend's options (stage masks' `sam`)."""

    checkpoint: str | None = Field(
        default=None, description="SAM checkpoint file (NERFOOT_SAM_CHECKPOINT sets it)."
    )
    model_type: ModelType | None = Field(
        default=None, description="SAM model (None: the one the checkpoint's file name names)."
    )


class SamBackend(MaskBackend):
    """SAM with each frame's box as the prompt; nothing is ever downloaded."""

    name: ClassVar[str] = "sam"

    def __init__(self, options: SamOptions) -> None:
        checkpoint = options.checkpoint
        if not checkpoint:
            raise InputError(
                "the sam mask backend needs a checkpoint file on disk: set "
                "NERFOOT_SAM_CHECKPOINT=/path/to/sam_vit_b_01ec64.pth (nothing is downloaded)",
                field="NERFOOT_SAM_CHECKPOINT",
            )
        path = Path(checkpoint)
        if not path.is_file():
            raise InputError("SAM checkpoint file is missing", path=path)
        kind = options.model_type or next((m for m in MODEL_TYPES if m in path.name), "vit_b")
        try:
            import segment_anything  # noqa: PLC0415 (optional dependency)
        except ImportError:
            raise InputError(
                "the sam mask backend needs the segment-anything package: "
                "pip install segment-anything",
                field="NERFOOT_MASKS_BACKEND",
            ) from None
        model = segment_anything.sam_model_registry[kind](checkpoint=str(path))
        self._predictor: Any = segment_anything.SamPredictor(model)

    def segment(
        self,
        frames: npt.NDArray[np.uint8],
        boxes: npt.NDArray[np.float64],
        progress: Progress,
    ) -> npt.NDArray[np.bool_]:
        """(N, H, W) masks, one SAM prediction per frame prompted by its box."""
        out = np.zeros(frames.shape[:3], dtype=bool)
        for i in progress.track(range(len(frames)), total=len(frames), description="sam"):
            self._predictor.set_image(cv2.cvtColor(frames[i], cv2.COLOR_BGR2RGB))
            masks, _, _ = self._predictor.predict(box=boxes[i], multimask_output=False)
            out[i] = np.asarray(masks[0], dtype=bool)
        return out
