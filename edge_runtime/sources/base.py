"""The camera source interface, its registry and the frame it yields."""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ValidationError

from edge_runtime.config import CameraConfig

Image = npt.NDArray[np.uint8]

SOURCES: dict[str, str] = {
    "opencv": "edge_runtime.sources.opencv:OpenCVSource",
    "folder": "edge_runtime.sources.folder:FolderSource",
    "synthetic": "edge_runtime.sources.synthetic_render:SyntheticSource",
    "sim": "edge_runtime.sources.sim:SimSource",
}
"""Backend name -> "module:Class", imported only when a camera uses it."""


@dataclass(frozen=True)
class Frame:
    """One decoded camera frame: BGR image, gateway monotonic capture time, sequence."""

    camera: str
    image: Image
    t: float
    seq: int


class SourceError(Exception):
    """A source could not be opened or read (the reader reconnects with backoff)."""


class CameraSource(ABC):
    """A stream of BGR images. `read()` returns None at the end of a finite source.

    `live` sources (RTSP, devices, simulations) never end: a failed read is an error. `paced`
    sources make a frame whenever asked (files, folders, simulations), so the reader paces
    them to the fps cap; unpaced ones (streams) run at their own rate and the reader skips
    frames beyond the cap instead of queueing them.
    """

    live: bool = True
    paced: bool = True
    options_model: ClassVar[type[BaseModel] | None] = None
    """the backend's typed `options` (unknown keys forbidden), checked with the config"""

    def __init__(self, config: CameraConfig, context: Mapping[str, Any]) -> None:
        self.config = config
        self.context = context

    @abstractmethod
    def open(self) -> None:
        """Open (or reopen) the stream; raise SourceError on failure or timeout."""

    @abstractmethod
    def read(self) -> Image | None:
        """The next image, None at the end; raise SourceError on a read failure."""

    @abstractmethod
    def close(self) -> None:
        """Release the stream; idempotent."""

    def stream_ms(self) -> float | None:
        """The stream's own timestamp of the image `read` returned last, in ms, where the
        source has one (None, or <= 0, when it has not): the reader refuses an image whose
        timestamp does not advance as a repeat."""
        return None


def source_class(kind: str) -> type[CameraSource]:
    """The backend class registered as `kind` (its module imported now)."""
    module_name, _, cls_name = SOURCES[kind].partition(":")
    cls: type[CameraSource] = getattr(importlib.import_module(module_name), cls_name)
    return cls


def create_source(config: CameraConfig, context: Mapping[str, Any] | None = None) -> CameraSource:
    """Instantiate the backend `config.kind` from the registry (imported lazily)."""
    return source_class(config.kind)(config, context or {})


def option_error(config: CameraConfig) -> ValidationError | None:
    """Why the camera's backend refuses its `options` (None: it takes them, or it has no
    typed model)."""
    model = source_class(config.kind).options_model
    if model is None:
        return None
    try:
        model.model_validate(config.options)
    except ValidationError as exc:
        return exc
    return None
