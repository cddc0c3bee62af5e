"""A work folder's (or bundle's) footprint and camera pose against a simulated truth.

Torch-free: runs in the gateway environment too. The footprint is compared in the robot
frame; only where the capture has no `facing_camera_frame` (so forward is a guess) is it
first turned over heading to its best match.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.affinity

from nerfoot.errors import InputError
from nerfoot.formats.capture import CAPTURE_JSON, CaptureTruth, load_truth
from nerfoot.formats.poses import read_poses
from nerfoot.geometry import Footprint
from nerfoot.geometry.types import Mat4
from trainer.nerf.plane import camera_height_tilt, fit_plane

FOOTPRINT_JSON = "footprint.json"
BUNDLE_JSON = "bundle.json"
REFINED_POSES = Path("field") / "poses.json"
POSES = "poses.json"
RECESS_M = 0.05
"""Recesses of the truth narrower than this are closed before `excess_m` is measured (the
SPEC's rule): no camera sees into a slot between two wheels or under a bumper mount, so a
footprint that spans one is not fat there."""
EXCESS_STEP_M = 0.002
"""The footprint's outline is sampled this finely for `excess_m`: a fifth of a pixel of the
gateway's floor grid, far below the targets it is compared with (2 cm)."""


@dataclass(frozen=True)
class Estimate:
    """What a work folder or bundle claims: footprint, height, camera over the floor."""

    footprint: Footprint
    height_m: float | None
    T_cam_floor: Mat4 | None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise InputError("missing or unreadable", path=path) from None
    except ValueError as exc:
        raise InputError(f"not JSON ({exc})", path=path) from None


def _poses_T_cam_floor(path: Path) -> Mat4 | None:
    if not path.exists():
        return None
    poses = read_poses(path)
    if len(poses) < 3:
        return None
    T_cf, _ = fit_plane(np.stack([poses[f] for f in sorted(poses)]))
    return T_cf


def read_estimate(folder: Path) -> Estimate:
    """The footprint and camera pose of a work folder (footprint.json, poses) or a bundle."""
    if (folder / BUNDLE_JSON).exists():
        obj = _read_json(folder / BUNDLE_JSON)
        try:
            robot = obj["robot"]
            fp = Footprint.from_json(robot["footprint_m"])
            cams = obj.get("cameras") or {}
            first = next(iter(cams.values()), None)
            T = np.asarray(first["T_cam_floor"], dtype=np.float64) if first else None
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"bad bundle ({exc})", path=folder / BUNDLE_JSON) from None
        return Estimate(fp, robot.get("height_m"), T)
    path = folder / FOOTPRINT_JSON
    obj = _read_json(path)
    try:
        fp = Footprint.from_json(obj["polygon_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"bad polygon ({exc})", path=path, field="polygon_m") from None
    poses = folder / REFINED_POSES if (folder / REFINED_POSES).exists() else folder / POSES
    height = obj.get("height_m")
    return Estimate(fp, float(height) if height is not None else None, _poses_T_cam_floor(poses))


def _has_facing(truth: CaptureTruth) -> bool:
    for root in (truth.root.parent, truth.root):
        path = root / CAPTURE_JSON
        if path.exists():
            return _read_json(path).get("facing_camera_frame") is not None
    return True


def best_heading(est: Footprint, truth: Footprint) -> tuple[Footprint, float]:
    """`est` turned about the robot origin to its best IoU with `truth`; the angle (deg)."""
    poly = est.shapely()

    def iou_at(deg: float) -> float:
        turned = shapely.affinity.rotate(poly, deg, origin=(0.0, 0.0))
        t = truth.shapely()
        return float(turned.intersection(t).area / turned.union(t).area)

    coarse = max(np.arange(0.0, 360.0, 2.0), key=iou_at)
    fine = max(np.arange(coarse - 2.0, coarse + 2.0, 0.1), key=iou_at)
    turned = shapely.affinity.rotate(poly, fine, origin=(0.0, 0.0))
    return Footprint(np.asarray(turned.exterior.coords)[:-1]), float(fine)


def closed_recesses(footprint: Footprint, width_m: float = RECESS_M) -> shapely.Polygon:
    """`footprint` with every recess narrower than `width_m` filled: a morphological closing
    (grow then shrink by half the width, mitred so that convex corners stay sharp)."""
    half = width_m / 2.0
    grown = footprint.shapely().buffer(half, join_style="mitre", mitre_limit=10.0)
    closed = grown.buffer(-half, join_style="mitre", mitre_limit=10.0)
    return closed.union(footprint.shapely())


def excess_m(footprint: Footprint, truth: Footprint) -> float:
    """The SPEC's `excess_m`: the largest distance from the footprint's outline to outside
    the truth (its recesses narrower than RECESS_M closed); 0 when it lies within it."""
    points = shapely.points(footprint.densified(EXCESS_STEP_M))
    return float(shapely.distance(closed_recesses(truth), points).max())


def truth_T_cam_floor(truth: CaptureTruth) -> Mat4:
    """The true camera over the capture's floor frame (fitted to the truth poses if absent)."""
    if truth.T_cam_floor is not None:
        return truth.T_cam_floor
    T_cf, _ = fit_plane(np.stack([truth.poses[f] for f in sorted(truth.poses)]))
    return T_cf


def evaluate_footprint(folder: Path, truth_folder: Path) -> dict[str, Any]:
    """The SPEC figures of `nerfoot eval footprint` (and a few more)."""
    est = read_estimate(folder)
    truth = load_truth(truth_folder)
    fp = est.footprint
    out: dict[str, Any] = {}
    if not _has_facing(truth):
        fp, angle = best_heading(fp, truth.footprint)
        out["heading_aligned_deg"] = angle
    t_area = truth.footprint.area
    out.update(
        {
            "iou": fp.iou(truth.footprint),
            "hausdorff_m": fp.hausdorff(truth.footprint),
            "area_m2": fp.area,
            "truth_area_m2": t_area,
            "area_error_pct": 100.0 * (fp.area - t_area) / t_area,
            "covers_truth_pct": 100.0
            * fp.shapely().intersection(truth.footprint.shapely()).area
            / t_area,
            # How far the truth's outline sticks out of the estimate (0 when it covers it):
            # where, and by how much, the footprint cuts into the robot.
            "truth_outside_max_m": float(
                shapely.distance(
                    fp.shapely(), shapely.points(truth.footprint.densified(0.002))
                ).max()
            ),
            "vertices": len(fp.points),
        }
    )
    out["uncovered_truth_pct"] = max(0.0, 100.0 - out["covers_truth_pct"])
    out["excess_m"] = excess_m(fp, truth.footprint)
    truth_height = _read_json(truth.root / FOOTPRINT_JSON).get("height_m")
    if est.height_m is not None and truth_height is not None:
        out["height_m"] = est.height_m
        out["height_error_m"] = est.height_m - float(truth_height)
    if est.T_cam_floor is not None:
        h, tilt = camera_height_tilt(est.T_cam_floor)
        th, ttilt = camera_height_tilt(truth_T_cam_floor(truth))
        out.update(
            {
                "camera_height_m": h,
                "camera_height_error_m": h - th,
                "camera_tilt_deg": tilt,
                "camera_tilt_error_deg": tilt - ttilt,
            }
        )
    else:
        out.update({"camera_height_error_m": None, "camera_tilt_error_deg": None})
    return out
