"""Mask backends: one small interface, picked by name from a registry (imported lazily)."""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel

from nerfoot.errors import InputError
from trainer.pipeline.stage import Progress

BACKENDS: dict[str, str] = {
    "classic": "trainer.masks.classic:ClassicBackend",
    "sam": "trainer.masks.sam:SamBackend",
}


class MaskBackend(ABC):
    """Segments the robot in every frame, given one (possibly interpolated) box per frame."""

    name: ClassVar[str]

    @abstractmethod
    def segment(
        self,
        frames: npt.NDArray[np.uint8],
        boxes: npt.NDArray[np.float64],
        progress: Progress,
    ) -> npt.NDArray[np.bool_]:
        """(N, H, W) robot masks for (N, H, W, 3) BGR frames and (N, 4) boxes."""


def make_backend(name: str, options: BaseModel) -> MaskBackend:
    """The backend registered as `name`, built with its `options` (stage masks' settings)."""
    if name not in BACKENDS:
        raise InputError(f"unknown mask backend {name!r}; known: {', '.join(BACKENDS)}")
    module_name, _, class_name = BACKENDS[name].partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    backend: MaskBackend = cls(options)
    return backend
