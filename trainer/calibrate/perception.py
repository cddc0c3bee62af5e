"""How far the gateway's own perception places the robot from where a capture's poses put
it, in one camera's view: the pose error the daemon's safety check must allow for there.

Every posed frame of a spin capture goes through what the daemon runs on a live frame
(`edge_runtime.perception`: the bundle's int8 segmenter, then the footprint fit, with no
tracker to smooth it; with crops on, as the gateway's `crops.enabled`, the robot the full
frame found is fitted again in its crop window, as the daemon does for a tracked robot,
where the bundle has a crop model) and the fitted
position is compared with the posed one. Both are in
the camera's calibrated floor frame, so no simulator truth is needed and a real camera is
measured the same way. The error is kept in image pixels (metres divided by
`floor_metres_per_pixel` at the robot), because the daemon carries it over the whole view:
the same few pixels of outline are centimetres near the camera and decimetres far away.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from edge_runtime.config import CropsConfig
from edge_runtime.perception.crops import robot_window_at
from edge_runtime.perception.pose import PoseFitter
from edge_runtime.perception.segmenter import Segmenter
from nerfoot.formats.bundle import Bundle, add_camera, load_bundle
from nerfoot.formats.capture import Image
from nerfoot.geometry import Camera, floor_metres_per_pixel, invert
from nerfoot.geometry.types import Mat4
from nerfoot.geometry.window import prism_corners

log = logging.getLogger(__name__)

POSE_ERROR_QUANTILE = 0.95
"""The figure the daemon plans with: the error 19 of 20 frames stay within. The largest
is one frame's outlier, which the tracker's gate and confirmation already catch."""


def pose_errors(
    bundle: Bundle,
    camera: Camera,
    T_cam_floor: Mat4,
    poses: Mapping[int, Mat4],
    frames: Iterable[tuple[int, Image]],
    *,
    crops: bool = CropsConfig().enabled,
) -> dict[str, Any]:
    """The daemon's single-frame pose error on the posed frames of a capture: quantiles in
    image pixels (`pose_error_px` is the `POSE_ERROR_QUANTILE` one) and in metres, and the
    posed frames the fit found no robot in; with `crops` (the gateway's `crops.enabled`),
    through the crop model where the bundle has one."""
    segmenter = Segmenter(bundle, "int8", threads=1)
    fitter = PoseFitter("capture", camera, T_cam_floor, bundle.footprint)
    prism = prism_corners(bundle.footprint, bundle.spec.robot.height_m)
    T_floor_cam = invert(T_cam_floor)
    metres, pixels, missed = [], [], 0
    for i, image in frames:
        if i not in poses:
            continue
        seen = fitter.observe(segmenter.infer(image), t=0.0)
        if seen and crops and segmenter.roi is not None:
            window = robot_window_at(
                fitter.camera,
                T_cam_floor,
                prism,
                seen[0].pose,
                slack_m=CropsConfig().slack_m,
                rule=segmenter.roi,
            )
            if window is not None:
                hint: list[float | None] = [seen[0].pose.yaw]
                seen = fitter.observe(segmenter.infer_window(image, window), 0.0, yaw_hints=hint)
        if not seen:
            missed += 1
            continue
        where = (T_floor_cam @ poses[i])[:2, 3]
        error = math.hypot(seen[0].pose.x - where[0], seen[0].pose.y - where[1])
        metres.append(error)
        pixels.append(error / float(floor_metres_per_pixel(camera, T_cam_floor, where)[0]))
    if not pixels:
        return {"pose_error_px": None, "frames": 0, "missed": missed}
    px, m = np.asarray(pixels), np.asarray(metres)
    figures = {
        "pose_error_px": round(float(np.quantile(px, POSE_ERROR_QUANTILE)), 3),
        "pose_error_px_median": round(float(np.median(px)), 3),
        "pose_error_px_max": round(float(px.max()), 3),
        "pose_error_m_median": round(float(np.median(m)), 4),
        "pose_error_m_p95": round(float(np.quantile(m, POSE_ERROR_QUANTILE)), 4),
        "frames": len(px),
        "missed": missed,
    }
    log.info("perception against the capture's poses: %s", figures)
    return figures


def record_pose_error(
    root: Path,
    name: str,
    poses: Mapping[int, Mat4],
    frames: Iterable[tuple[int, Image]],
    *,
    crops: bool = CropsConfig().enabled,
) -> dict[str, Any]:
    """`pose_errors` of the bundle at `root` on the capture of its camera `name`, kept in
    it: `cameras.<name>.pose_error_px` and `metrics.calibration.<name>.perception`
    (`nerfoot calibrate` writes both as it adds a camera)."""
    bundle = load_bundle(root)
    calib = bundle.camera(name)
    figures = pose_errors(bundle, calib.camera, calib.T_cam_floor, poses, frames, crops=crops)
    add_camera(
        root,
        name,
        calib.camera,
        calib.T_cam_floor,
        replace=True,
        metrics={"perception": figures},
        pose_error_px=figures["pose_error_px"],
    )
    return figures
