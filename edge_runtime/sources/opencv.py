"""OpenCV source: video files, RTSP/HTTP URLs and V4L2 devices, with open/read timeouts
and hardware decoding where OpenCV's backend offers it."""

from __future__ import annotations

import logging
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from edge_runtime.sources.base import CameraSource, Image, SourceError

log = logging.getLogger(__name__)

ACCELERATION = {
    "none": cv2.VIDEO_ACCELERATION_NONE,
    "any": cv2.VIDEO_ACCELERATION_ANY,
    "vaapi": cv2.VIDEO_ACCELERATION_VAAPI,
    "mfx": cv2.VIDEO_ACCELERATION_MFX,
    "d3d11": cv2.VIDEO_ACCELERATION_D3D11,
    "drm": cv2.VIDEO_ACCELERATION_DRM,
}
"""`hw_acceleration` names and OpenCV's `VideoAccelerationType` values."""


class OpenCVOptions(BaseModel):
    """The `options` of an `opencv` camera."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    hw_acceleration: Literal["none", "any", "vaapi", "mfx", "d3d11", "drm"] = Field(
        default="any",
        description="hardware decoding (CAP_PROP_HW_ACCELERATION): `any` takes what OpenCV's "
        "FFmpeg backend finds on the box and decodes in software where there is none; `none` "
        "always decodes in software",
    )
    hw_device: int = Field(
        default=-1, ge=-1, description="the decoder device's index (-1: the backend's choice)"
    )


class OpenCVSource(CameraSource):
    """`cv2.VideoCapture` with FFmpeg's open and read timeouts set from the config, and
    hardware decoding as `options` ask (`OpenCVOptions`)."""

    options_model = OpenCVOptions
    hw_decode = False
    """whether the open stream is decoded in hardware"""

    def open(self) -> None:
        """Open the file, URL or device."""
        self.close()
        src = self.config.source
        self.live = "://" in src or src.startswith("/dev/") or src.isdigit()
        self.paced = not self.live
        params = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
            int(self.config.open_timeout_s * 1000),
            cv2.CAP_PROP_READ_TIMEOUT_MSEC,
            int(self.config.read_timeout_s * 1000),
        ]
        options = OpenCVOptions.model_validate(self.config.options)
        if not src.startswith("/dev/") and not src.isdigit():  # decoders only, not V4L2 frames
            params += [
                cv2.CAP_PROP_HW_ACCELERATION,
                ACCELERATION[options.hw_acceleration],
                cv2.CAP_PROP_HW_DEVICE,
                options.hw_device,
            ]
        target: int | str = int(src) if src.isdigit() else src
        cap = cv2.VideoCapture(target, cv2.CAP_ANY, params)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open {src}")
        if self.live:
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        hw_decode = int(cap.get(cv2.CAP_PROP_HW_ACCELERATION)) != cv2.VIDEO_ACCELERATION_NONE
        if hw_decode != self.hw_decode:  # said once, and again only if it changes
            log.info("camera %s: hardware decoding %s", src, "on" if hw_decode else "off")
        self.hw_decode = hw_decode
        self._cap: cv2.VideoCapture | None = cap

    def read(self) -> Image | None:
        """The next decoded frame; None at the end of a file."""
        cap = getattr(self, "_cap", None)
        if cap is None:
            raise SourceError("not open")
        ok, image = cap.read()
        if not ok:
            if self.live:
                raise SourceError(f"read failed on {self.config.source}")
            return None
        return np.asarray(image, dtype=np.uint8)

    def stream_ms(self) -> float | None:
        """`CAP_PROP_POS_MSEC` of the last frame read (file position, stream pts, V4L2 buffer
        time; 0 where the backend has none)."""
        cap = getattr(self, "_cap", None)
        return None if cap is None else float(cap.get(cv2.CAP_PROP_POS_MSEC))

    def close(self) -> None:
        """Release the capture."""
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()
            self._cap = None
