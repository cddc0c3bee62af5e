"""The field seen from straight above with the footprint drawn over it (report figure)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, Footprint, floor_to_image, look_at
from trainer.dataset.renderer import Renderer


def downward_view(
    renderer: Renderer, footprint: Footprint, height_m: float, size: int = 320
) -> npt.NDArray[np.uint8]:
    """RGB image of the robot from above (forward = image up), footprint outlined in green."""
    centre = footprint.points.mean(axis=0)
    extent = float(np.ptp(footprint.points, axis=0).max())
    distance = height_m + 3.0 * extent
    f = size * distance / (1.6 * extent)
    cam = Camera(size, size, f, f, (size - 1) / 2, (size - 1) / 2)
    eye = np.array([centre[0], centre[1], distance])
    T = look_at(eye, [centre[0], centre[1], 0.0], up=(1.0, 0.0, 0.0))
    rgb, _ = renderer(cam, T)
    img = np.clip(rgb * 255.0, 0, 255).astype(np.uint8)
    px = floor_to_image(cam, T, footprint.densified(0.01))
    cv2.polylines(img, [np.round(px).astype(np.int32).reshape(-1, 1, 2)], True, (40, 255, 40), 1)
    return np.ascontiguousarray(img)
