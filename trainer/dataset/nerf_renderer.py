"""The real renderer of stage dataset: the radiance field trained by stage nerf."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfoot.geometry import Camera
from nerfoot.geometry.types import Mat4
from trainer.dataset.renderer import RGB, Alpha
from trainer.nerf import load_field, render_view


class NerfRenderer:
    """The trained radiance field (`trainer.nerf.load_field` / `render_view`)."""

    def __init__(self, field_dir: Path) -> None:
        self._field = load_field(field_dir)

    @classmethod
    def for_work(cls, work: Path) -> NerfRenderer:
        """The field of a work folder (DIR/field)."""
        return cls(work / "field")

    def __call__(self, camera: Camera, T_cam_robot: Mat4) -> tuple[RGB, Alpha]:
        """Render the field at this camera: premultiplied RGB on black and opacity."""
        rgb, alpha = render_view(self._field, camera, T_cam_robot)
        return np.clip(rgb, 0.0, 1.0), np.clip(alpha, 0.0, 1.0)
