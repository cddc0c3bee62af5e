"""Foreground evidence from a frame and the background, with cast shadows suppressed.

A shadow on the floor darkens the background but keeps its chromaticity (and its
texture); the robot changes the colour. So a pixel that differs from the background only
by a brightness ratio in a shadow's range, with the same chromaticity, is not the robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Image = npt.NDArray[np.float32]


@dataclass(frozen=True)
class ShadowModel:
    """Thresholds of the shadow test (brightness ratio range, chromaticity tolerance)."""

    ratio_min: float = 0.55
    ratio_max: float = 0.92
    chroma_tol: float = 0.02


def evidence(
    frame: Image, background: Image, noise: float, shadows: Sequence[ShadowModel]
) -> tuple[npt.NDArray[np.float32], list[npt.NDArray[np.bool_]]]:
    """Per pixel: the colour difference in units of the noise level, and the shadow mask of
    each of `shadows` (one comparison of the frame with the background serves them all).

    `frame` and `background` are (h, w, 3) float, the frame already gain-compensated.
    """
    diff = np.linalg.norm(frame - background, axis=2) / max(noise, 1e-3)
    return diff.astype(np.float32), shadow_tests(frame, background, shadows)


MIN_CHROMA_SUM = 60.0
"""A background darker than this (sum of its channels) carries no reliable chromaticity."""


def shadow_tests(
    frame: Image, background: Image, shadows: Sequence[ShadowModel]
) -> list[npt.NDArray[np.bool_]]:
    """For each of `shadows`: the pixels that look like the background darkened or lit
    (same chromaticity)."""
    ratio, chroma, bsum = _compare(frame, background)
    bright = bsum > MIN_CHROMA_SUM
    return [
        np.asarray(
            (ratio >= m.ratio_min) & (ratio <= m.ratio_max) & (chroma <= m.chroma_tol) & bright
        )
        for m in shadows
    ]


def chroma_differs(frame: Image, background: Image, tol: float) -> npt.NDArray[np.bool_]:
    """Pixels whose chromaticity is more than `tol` from the background's, however bright:
    not the background in any light."""
    _, chroma, bsum = _compare(frame, background)
    return np.asarray((chroma > tol) & (bsum > MIN_CHROMA_SUM))


def _compare(
    frame: Image, background: Image
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Brightness ratio, chromaticity distance (largest channel) and background brightness."""
    fsum = frame.sum(axis=2) + 1.0
    bsum = background.sum(axis=2) + 1.0
    chroma = np.abs(frame / fsum[..., None] - background / bsum[..., None]).max(axis=2)
    return fsum / bsum, chroma, bsum


def noise_level(frame: Image, background: Image, outside: npt.NDArray[np.bool_]) -> float:
    """Robust scale of the colour difference where the frame shows the background."""
    if outside.sum() < 50:
        return 6.0
    d = np.linalg.norm(frame[outside] - background[outside], axis=1)
    return float(max(2.0, 1.4826 * np.median(d) + 1.0))
