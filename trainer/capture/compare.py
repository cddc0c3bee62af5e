"""How far apart two models of one camera put the same rays, in pixels (`nerfoot lens
compare`): what a calibration's error, or the field-of-view fallback's, costs in the image."""

from __future__ import annotations

import numpy as np

from nerfoot.errors import InputError
from nerfoot.geometry import Camera

GRID_CELLS = 64
"""Grid points across the image's width (and as many per pixel down its height)."""


def camera_gap(camera: Camera, truth: Camera) -> dict[str, float]:
    """Where `camera` projects the ray `truth` sees at each pixel of a grid spanning the
    image, edges included: the distance to that pixel, median, 95th percentile and largest,
    and its mean at the image's four corners."""
    if (camera.width, camera.height) != (truth.width, truth.height):
        raise InputError(
            f"{camera.width}x{camera.height} against {truth.width}x{truth.height}: "
            "not the same image size",
            field="CAMERA",
        )
    step = (truth.width - 1) / GRID_CELLS
    us = np.linspace(0.0, truth.width - 1.0, GRID_CELLS + 1)
    vs = np.linspace(0.0, truth.height - 1.0, round((truth.height - 1) / step) + 1)
    uu, vv = np.meshgrid(us, vs)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    gap = np.linalg.norm(camera.project(truth.unproject(uv)) - uv, axis=1)
    corners = np.array([0, len(us) - 1, uu.size - len(us), uu.size - 1])
    return {
        "median_px": float(np.median(gap)),
        "p95_px": float(np.percentile(gap, 95)),
        "max_px": float(gap.max()),
        "corners_px": float(gap[corners].mean()),
    }
