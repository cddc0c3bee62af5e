"""What a real camera and detector add to a clean render: sensor noise, exposure, box noise."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.capture import Box

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SensorNoise:
    """A cheap CCTV sensor: slight defocus, per-channel gain drift, read noise."""

    blur_sigma_px: float = 0.6
    read_noise: float = 2.5
    """Gaussian noise, in 8-bit grey levels."""
    gain_jitter: float = 0.02
    """Per-frame white-balance change (relative, per channel)."""

    def apply(self, bgr: npt.NDArray[np.uint8], rng: np.random.Generator) -> npt.NDArray[np.uint8]:
        """A noisy copy of `bgr`."""
        img = bgr.astype(np.float32)
        if self.blur_sigma_px > 0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), self.blur_sigma_px), np.float32)
        gain = 1.0 + rng.normal(0.0, self.gain_jitter, 3).astype(np.float32)
        img = img * gain[None, None, :]
        # OpenCV's generator, seeded from ours, is 3x faster than numpy's normal here.
        noise = np.empty((img.shape[0], img.shape[1] * img.shape[2]), np.float32)
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(noise, np.zeros(1), np.full(1, self.read_noise))
        img += noise.reshape(img.shape)
        out: npt.NDArray[np.uint8] = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        return out


@dataclass(frozen=True)
class DetectorNoise:
    """A detector's boxes: corners off by a few pixels, sometimes loose, sometimes missing."""

    sigma_px: float = 1.5
    loose_prob: float = 0.1
    loose_px: float = 4.0
    missing_prob: float = 0.03
    min_pixels: int = 50

    def box(self, mask: npt.NDArray[np.bool_], rng: np.random.Generator) -> Box | None:
        """A noisy box around the silhouette `mask`, or None (missed detection)."""
        if int(mask.sum()) < self.min_pixels or rng.random() < self.missing_prob:
            return None
        ys, xs = np.nonzero(mask)
        exact = np.array([xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5])
        noisy = exact + rng.normal(0.0, self.sigma_px, 4)
        if rng.random() < self.loose_prob:
            noisy += np.array([-1.0, -1.0, 1.0, 1.0]) * rng.uniform(0.0, self.loose_px, 4)
        h, w = mask.shape
        x1, x2 = np.clip(noisy[[0, 2]], -0.5, w - 0.5)
        y1, y2 = np.clip(noisy[[1, 3]], -0.5, h - 0.5)
        if x2 - x1 < 2.0 or y2 - y1 < 2.0:
            return None
        return Box(float(x1), float(y1), float(x2), float(y2))


def smooth_noise(
    rng: np.random.Generator, n: int, cutoff: int, dims: int = 1
) -> npt.NDArray[np.float64]:
    """(n, dims) smooth random signals with unit peak amplitude (white noise, low-passed)."""
    raw = rng.normal(0.0, 1.0, (n + 2 * cutoff, dims))
    kernel = np.hanning(2 * cutoff + 1)
    out = np.stack([np.convolve(raw[:, d], kernel, mode="same") for d in range(dims)], axis=1)
    out = out[cutoff : cutoff + n]
    peak = float(np.abs(out).max()) or 1.0
    result: npt.NDArray[np.float64] = out / peak
    return result
