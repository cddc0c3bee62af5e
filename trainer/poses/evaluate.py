"""Masks and poses of a work folder against a simulated capture's truth (`nerfoot eval poses`).

- mask IoU per frame (mean, min) against `truth/masks`;
- spin-angle error: per frame, the rotation about the true up axis between the estimated
  and the true robot frame, after removing the one free global offset (RMS, degrees);
- spin-axis position error: the horizontal distance, in metres, between the estimated
  and the true points where the spin axis meets the floor, both in the camera frame;
  `scale_error_pct` is how much farther from the camera the estimate puts the axis
  (a scale error: with `camera_height_m` given, a floor placed too high shows here);
- camera height error (percent; zero by construction when capture.json gives
  `camera_height_m`) and camera tilt error: the angle between the estimated and the
  true floor normal in the camera frame (degrees).

The same pose figures of `field/poses.json` (stage nerf's photometric plane refinement,
stood on the floor) come as `refined` when the folder has been trained that far.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError
from nerfoot.formats.capture import load_truth
from nerfoot.formats.poses import read_poses
from nerfoot.geometry import mask_iou
from nerfoot.geometry.types import Mat4

POSES_JSON = "poses.json"
REFINED_POSES_JSON = "field/poses.json"


def _mask_ious(work: Path, truth_masks: Path) -> npt.NDArray[np.float64]:
    ious = []
    for truth_path in sorted(truth_masks.glob("*.png")):
        est_path = work / "masks" / truth_path.name
        est = cv2.imread(str(est_path), cv2.IMREAD_GRAYSCALE)
        if est is None:
            raise InputError("mask is missing (run `nerfoot train --until masks`)", path=est_path)
        truth = np.asarray(cv2.imread(str(truth_path), cv2.IMREAD_GRAYSCALE))
        ious.append(mask_iou(np.asarray(est) > 0, truth > 0))
    return np.asarray(ious)


def _height(T: Mat4) -> float:
    """Camera centre above the floor of a T_cam_robot (robot origin on the floor)."""
    return float(-(T[:3, 2] @ T[:3, 3]))


def evaluate_poses(work: Path, truth_dir: Path) -> dict[str, Any]:
    """The `nerfoot eval poses --json` object: stage masks and poses, plus (as `refined`)
    the field's refined poses of stage nerf when the work folder has them."""
    truth = load_truth(truth_dir)
    ious = _mask_ious(work, truth.root / "masks")
    out: dict[str, Any] = {
        "frames": len(truth.poses),
        "mask_iou_mean": round(float(ious.mean()), 4),
        "mask_iou_min": round(float(ious.min()), 4),
        **pose_errors(read_poses(work / POSES_JSON), truth.poses, work / POSES_JSON),
    }
    refined = work / REFINED_POSES_JSON
    if refined.exists():
        out["refined"] = pose_errors(read_poses(refined), truth.poses, refined)
    return out


def pose_errors(est: dict[int, Mat4], true: dict[int, Mat4], source: Path) -> dict[str, Any]:
    """Spin-angle, axis, scale, height and tilt errors of estimated poses against the truth."""
    common = sorted(set(est) & set(true))
    if not common:
        raise InputError("no frame in common with the truth", path=source)
    up_true = np.mean([true[f][:3, 2] for f in common], axis=0)
    up_true /= np.linalg.norm(up_true)
    up_est = np.mean([est[f][:3, 2] for f in common], axis=0)
    up_est /= np.linalg.norm(up_est)
    h_true = float(np.mean([_height(true[f]) for f in common]))
    h_est = float(np.mean([_height(est[f]) for f in common]))
    # Spin angle: rotation about z between the true and the estimated robot frames.
    deltas = []
    for f in common:
        R = true[f][:3, :3].T @ est[f][:3, :3]
        deltas.append(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))
    d = np.asarray(deltas)
    offset = float(np.angle(np.mean(np.exp(1j * d))))
    resid = np.angle(np.exp(1j * (d - offset)))
    o_true = np.mean([true[f][:3, 3] for f in common], axis=0)
    o_est = np.mean([est[f][:3, 3] for f in common], axis=0)

    def horizontal(v: npt.NDArray[np.float64]) -> float:
        return float(np.linalg.norm(v - (v @ up_true) * up_true))

    tilt = float(np.degrees(np.arccos(np.clip(up_est @ up_true, -1.0, 1.0))))
    return {
        "posed": len(common),
        "spin_angle_rms_deg": round(float(np.degrees(np.sqrt(np.mean(resid**2)))), 4),
        "axis_error_m": round(horizontal(o_est - o_true), 4),
        "scale_error_pct": round(100.0 * (np.linalg.norm(o_est) / np.linalg.norm(o_true) - 1), 3),
        "camera_height_m": round(h_est, 4),
        "camera_height_error_pct": round(100.0 * abs(h_est - h_true) / h_true, 3),
        "camera_tilt_error_deg": round(tilt, 4),
    }
