"""OpenCV source: video files, RTSP/HTTP URLs and V4L2 devices, with open/read timeouts."""

from __future__ import annotations

import logging

import cv2
import numpy as np

from edge_runtime.sources.base import CameraSource, Image, SourceError

log = logging.getLogger(__name__)


class OpenCVSource(CameraSource):
    """`cv2.VideoCapture` with FFmpeg's open and read timeouts set from the config."""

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
        target: int | str = int(src) if src.isdigit() else src
        cap = cv2.VideoCapture(target, cv2.CAP_ANY, params)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open {src}")
        if self.live:
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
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
