"""Image-folder source: the images of a folder in name order, as a finite stream."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from edge_runtime.sources.base import CameraSource, Image, SourceError

_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp"}


class FolderSource(CameraSource):
    """Reads `source/*.png|jpg|bmp` in sorted order."""

    live = False

    def open(self) -> None:
        """List the folder's images."""
        root = Path(self.config.source)
        if not root.is_dir():
            raise SourceError(f"no such folder {root}")
        self._files = sorted(p for p in root.iterdir() if p.suffix.lower() in _SUFFIXES)
        if not self._files:
            raise SourceError(f"no images in {root}")
        self._next = 0

    def read(self) -> Image | None:
        """The next image; None after the last."""
        if self._next >= len(self._files):
            return None
        path = self._files[self._next]
        self._next += 1
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise SourceError(f"cannot decode {path}")
        return np.asarray(image, dtype=np.uint8)

    def close(self) -> None:
        """Nothing to release."""
