"""Seeded sensor read noise for simulated cameras, so they behave like real ones.

A real sensor never delivers the same picture twice; a noiseless render of a still robot
does, and the reader refuses repeated pictures (a frozen camera). Without noise a stopped
robot in a simulation would stay stopped for ever (stopped -> identical frames -> stale ->
stopped). Gaussian read noise is drawn once per image size into a bank a little longer
than one image, and each frame adds a window of it at a fresh offset: consecutive frames
differ at almost every pixel for two saturating adds (0.04 ms at 640x480) instead of
~8 ms for a fresh draw (`nerfoot.sim.noise.SensorNoise`).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from edge_runtime.sources.base import Image

DEFAULT_SIGMA = 1.0
"""grey levels: below what a segmenter notices, above zero at most pixels"""
_SLACK = 1 << 16
"""bank length beyond one image: the number of distinct offsets"""


class ReadNoise:
    """Adds seeded read noise of `sigma` grey levels to each image (0 adds nothing)."""

    def __init__(self, sigma: float, seed: int) -> None:
        self.sigma = sigma
        self._rng = np.random.default_rng(seed)
        self._bank: tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]] | None = None
        self._offset = 0

    def _banks(self, size: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
        if self._bank is None or self._bank[0].size < size + _SLACK:
            draw = np.rint(self._rng.normal(0.0, self.sigma, size + _SLACK))
            draw = np.clip(draw, -255, 255)
            self._bank = (
                np.maximum(draw, 0).astype(np.uint8),
                np.maximum(-draw, 0).astype(np.uint8),
            )
        return self._bank

    def apply(self, image: Image) -> Image:
        """A noisy copy of `image` (the image itself when sigma is 0)."""
        if self.sigma <= 0.0 or image.size == 0:
            return image
        pos, neg = self._banks(image.size)
        # a fresh offset, never the last one: two frames never get the same noise
        self._offset = (self._offset + int(self._rng.integers(1, _SLACK))) % _SLACK
        window = slice(self._offset, self._offset + image.size)
        plus = pos[window].reshape(image.shape)
        minus = neg[window].reshape(image.shape)
        out: Image = np.asarray(cv2.subtract(cv2.add(image, plus), minus), dtype=np.uint8)
        return out
