"""A calibrated camera against a simulated capture's truth (`nerfoot eval calibration`):
camera height and tilt, and the bundle's footprint drawn with the calibration at the true
robot poses against the true footprint's mask (CCR), issue 31's targets."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.capture import load_truth
from nerfoot.geometry import Pose2D, ccr, invert
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.geometry.types import Mat4
from trainer.nerf.plane import camera_height_tilt


def _pose_on_floor(T_floor_robot: Mat4) -> Pose2D:
    """The robot's floor pose (x, y, heading) of a robot-in-floor transform."""
    R = T_floor_robot[:3, :3]
    return Pose2D(
        float(T_floor_robot[0, 3]), float(T_floor_robot[1, 3]), float(np.arctan2(R[1, 0], R[0, 0]))
    )


def evaluate_calibration(bundle_dir: Path, name: str, truth_dir: Path) -> dict[str, Any]:
    """Camera height error (percent), tilt error (degrees: the angle between the estimated
    and the true floor normal in the camera frame) and the CCR, per truth frame, of the
    bundle's footprint drawn through `cameras.<name>` at the true robot pose against the
    true footprint drawn through the true camera (mean and min)."""
    bundle = load_bundle(bundle_dir, verify_models=False)
    cam = bundle.camera(name)
    truth = load_truth(truth_dir)
    if truth.T_cam_floor is None:
        raise InputError("camera.json has no T_cam_floor", path=truth_dir, field="T_cam_floor")
    T_true = np.asarray(truth.T_cam_floor)
    T_est = cam.T_cam_floor
    normal = float(np.clip(T_est[:3, 2] @ T_true[:3, 2], -1.0, 1.0))
    ccrs = []
    for _, T_cam_robot in sorted(truth.poses.items()):
        pose = _pose_on_floor(invert(T_true) @ T_cam_robot)
        drawn = footprint_mask(bundle.footprint, pose, cam.camera, T_est)
        true = footprint_mask(truth.footprint, pose, cam.camera, T_true)
        ccrs.append(ccr(drawn, true))
    h_est, h_true = camera_height_tilt(T_est)[0], camera_height_tilt(T_true)[0]
    return {
        "camera": name,
        "camera_height_m": round(h_est, 4),
        "true_camera_height_m": round(h_true, 4),
        "camera_height_error_pct": round(100 * abs(h_est - h_true) / h_true, 3),
        "tilt_error_deg": round(float(np.degrees(np.arccos(normal))), 4),
        "footprint_ccr_mean": round(float(np.mean(ccrs)), 4),
        "footprint_ccr_min": round(float(np.min(ccrs)), 4),
        "frames": len(ccrs),
    }
