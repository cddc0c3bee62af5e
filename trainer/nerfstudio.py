"""Export a capture and its poses as nerfstudio's `transforms.json`.

nerfstudio's parser (`nerfstudio/data/dataparsers/nerfstudio_dataparser.py`) reads
`fl_x, fl_y, cx, cy, w, h` (and `k1, k2, p1, p2`, `camera_model`) at the top level, and
per frame `file_path`, `transform_matrix` (camera-to-world, OpenGL camera axes: x right,
y up, z backward) and `mask_path` (white = keep). The world here is the robot frame, so
the field is trained on the robot alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.atomic import write_json
from nerfoot.formats.capture import Capture
from nerfoot.geometry import invert
from nerfoot.geometry.types import Mat4
from trainer.poses.spin import SpinModel

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenCV camera axes (x right, y down, z forward) to OpenGL's (x right, y up, z back)."""


def transform_matrix(T_cam_world: Mat4) -> Mat4:
    """nerfoot's `T_cam_world` (OpenCV axes) as nerfstudio's camera-to-world matrix."""
    out: Mat4 = invert(T_cam_world) @ CV_TO_GL
    return out


def transforms(
    capture: Capture, model: SpinModel, mask_name: str, image_dir: str
) -> dict[str, Any]:
    """The transforms.json object for a work folder (paths relative to the work folder)."""
    cam = capture.camera
    k1, k2, p1, p2, k3 = cam.dist
    frames = [
        {
            "file_path": f"{image_dir}/{mask_name.format(f)}",
            "mask_path": f"masks/{mask_name.format(f)}",
            "transform_matrix": transform_matrix(model.T_cam_robot(f)).tolist(),
            "colmap_im_id": f,
        }
        for f in sorted(model.angles)
    ]
    out: dict[str, Any] = {
        "camera_model": "OPENCV",
        "fl_x": cam.fx,
        "fl_y": cam.fy,
        "cx": cam.cx + 0.5,
        "cy": cam.cy + 0.5,
        "w": cam.width,
        "h": cam.height,
        "k1": k1,
        "k2": k2,
        "k3": k3,
        "p1": p1,
        "p2": p2,
        "frames": frames,
    }
    return out


def write_transforms(
    path: Path, capture: Capture, model: SpinModel, mask_name: str, image_dir: str = "images"
) -> None:
    """Write `transforms.json` atomically (the images are written by `write_images`)."""
    write_json(path, transforms(capture, model, mask_name, image_dir))
