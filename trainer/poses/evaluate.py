"""Masks and poses of a work folder against a simulated capture's truth (`nerfoot eval poses`).

- mask IoU per frame (mean, min) against `truth/masks`;
- spin-angle error: per frame, the rotation about the true up axis between the estimated
  and the true robot frame, after removing the one free global offset (RMS, degrees);
- spin-axis position error: the horizontal distance, in metres, between the estimated
  and the true points where the spin axis meets the floor, both in the camera frame;
  `scale_error_pct` is how much farther from the camera the estimate puts the axis
  (a scale error: with `camera_height_m` given, a floor placed too high shows here).
  It is split (`axis_along_view_m`, signed, + farther; `axis_across_view_m`) along and
  across the camera's ground direction to the robot: a tilt towards the robot turns into
  a scale error through `camera_height_m` and shows only along
  (docs/lab/2026-12-24-poses-sessions.md);
- camera height error (percent; zero by construction when capture.json gives
  `camera_height_m`) and camera tilt error: the angle between the estimated and the
  true floor normal in the camera frame (degrees);
- `mask_errors`: the masks' false and missed pixels as percent of the true robot area,
  each split into the 1-px band either side of the true outline (`edge`) and the rest
  (`off_edge`): off-edge false pixels are floor taken for robot (shadow, a wrong
  background model), which tilt the poses (docs/lab/2026-12-24-poses-sessions.md).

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
from trainer.nerf.metrics import mask_edge

POSES_JSON = "poses.json"
REFINED_POSES_JSON = "field/poses.json"


def mask_scores(work: Path, truth_masks: Path) -> tuple[npt.NDArray[np.float64], dict[str, float]]:
    """Per-frame mask IoU, and the false and missed pixels (percent of the true area) in
    and off the 1-px band around the true outline."""
    ious = []
    counts = dict.fromkeys(("false_edge", "false_off_edge", "missed_edge", "missed_off_edge"), 0)
    area = 0
    for truth_path in sorted(truth_masks.glob("*.png")):
        est_path = work / "masks" / truth_path.name
        read = cv2.imread(str(est_path), cv2.IMREAD_GRAYSCALE)
        if read is None:
            raise InputError("mask is missing (run `nerfoot train --until masks`)", path=est_path)
        est = np.asarray(read) > 0
        truth = np.asarray(cv2.imread(str(truth_path), cv2.IMREAD_GRAYSCALE)) > 0
        ious.append(mask_iou(est, truth))
        edge = mask_edge(truth)
        for kind, wrong in (("false", est & ~truth), ("missed", truth & ~est)):
            counts[f"{kind}_edge"] += int((wrong & edge).sum())
            counts[f"{kind}_off_edge"] += int((wrong & ~edge).sum())
        area += int(truth.sum())
    errors = {f"{k}_pct": round(100.0 * v / max(area, 1), 3) for k, v in counts.items()}
    return np.asarray(ious), errors


def _height(T: Mat4) -> float:
    """Camera centre above the floor of a T_cam_robot (robot origin on the floor)."""
    return float(-(T[:3, 2] @ T[:3, 3]))


def evaluate_poses(work: Path, truth_dir: Path) -> dict[str, Any]:
    """The `nerfoot eval poses --json` object: stage masks and poses, plus (as `refined`)
    the field's refined poses of stage nerf when the work folder has them."""
    truth = load_truth(truth_dir)
    ious, mask_errors = mask_scores(work, truth.root / "masks")
    out: dict[str, Any] = {
        "frames": len(truth.poses),
        "mask_iou_mean": round(float(ious.mean()), 4),
        "mask_iou_min": round(float(ious.min()), 4),
        "mask_errors": mask_errors,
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

    def horizontal(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.asarray(v - (v @ up_true) * up_true)

    axis = horizontal(o_est - o_true)
    ground = horizontal(o_true)
    ground /= max(float(np.linalg.norm(ground)), 1e-12)
    along = float(axis @ ground)
    tilt = float(np.degrees(np.arccos(np.clip(up_est @ up_true, -1.0, 1.0))))
    return {
        "posed": len(common),
        "spin_angle_rms_deg": round(float(np.degrees(np.sqrt(np.mean(resid**2)))), 4),
        "axis_error_m": round(float(np.linalg.norm(axis)), 4),
        "axis_along_view_m": round(along, 4),
        "axis_across_view_m": round(float(np.linalg.norm(axis - along * ground)), 4),
        "scale_error_pct": round(100.0 * (np.linalg.norm(o_est) / np.linalg.norm(o_true) - 1), 3),
        "camera_height_m": round(h_est, 4),
        "camera_height_error_pct": round(100.0 * abs(h_est - h_true) / h_true, 3),
        "camera_tilt_error_deg": round(tilt, 4),
    }
