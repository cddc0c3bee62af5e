"""Calibrate one more camera of a bundle: masks and poses of the capture (stage masks and
poses, the capture's own metric scale), the robot checked to be the bundle's, the bundle's
robot drawn over the masks, `cameras.<name>` written."""

from __future__ import annotations

import logging
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from nerfoot.errors import InputError
from nerfoot.formats.bundle import BUNDLE_JSON, add_camera, camera_entry, load_bundle
from nerfoot.formats.capture import load_capture
from nerfoot.formats.poses import read_poses
from trainer.calibrate.perception import pose_errors
from trainer.calibrate.quality import prism_iou
from trainer.calibrate.robot_check import RobotSize, check_same_robot, measured_size, posed_model
from trainer.dataset.stage import floor_pose
from trainer.pipeline.runner import RunSummary, run_pipeline
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.stage import read_masks, silhouette_views

log = logging.getLogger(__name__)

HULL_VIEWS = 24
"""Frames whose silhouettes carve the visual hull the robot is measured on (stage poses'
quick profile uses as many)."""

CAMERA_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
"""A camera name: what zenoh keys and goal messages carry (`{"camera": NAME}`)."""


class CalibrateOptions(BaseModel):
    """What `nerfoot calibrate` is asked to do, besides the capture and the bundle."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str | None = Field(default=None, description="camera name; None: the capture's name")
    force: bool = Field(default=False, description="replace a camera of that name")
    work: Path | None = Field(
        default=None, description="keep masks and poses here; None: a temporary folder"
    )
    profile: str = Field(default="quick", description="pipeline profile of masks and poses")
    stages: dict[str, str] | None = Field(
        default=None, description="stage registry override (name -> module:Class), for tests"
    )


@dataclass(frozen=True)
class Calibration:
    """What was written, and how well the bundle's robot explains the capture."""

    name: str
    camera: dict[str, Any]
    quality: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """The `nerfoot calibrate --json` object."""
        return {"name": self.name, "camera": self.camera, **self.quality}


@contextmanager
def _work_folder(work: Path | None) -> Iterator[Path]:
    if work is not None:
        work.mkdir(parents=True, exist_ok=True)
        yield work
        return
    with tempfile.TemporaryDirectory(prefix="nerfoot-calibrate-") as tmp:
        yield Path(tmp)


def _pose(capture_dir: Path, work: Path, options: CalibrateOptions) -> RunSummary:
    """Stages masks and poses on the capture; one that cannot be posed is an InputError
    naming it."""
    try:
        return run_pipeline(capture_dir, work, "poses", options.profile, options.stages)
    except (InputError, ValueError, RuntimeError) as exc:
        raise InputError(f"cannot be posed ({exc})", path=capture_dir) from None


def calibrate(capture_dir: Path, bundle_dir: Path, options: CalibrateOptions) -> Calibration:
    """Add the camera of `capture_dir` (the bundle's robot spinning in its view) to the
    bundle at `bundle_dir`; InputError, bundle untouched, on any refusal."""
    bundle = load_bundle(bundle_dir, verify_models=False)
    capture = load_capture(capture_dir)
    name = capture.name if options.name is None else options.name
    if not CAMERA_NAME.match(name):
        raise InputError(f"{name!r} is not a camera name (letters, digits, _ . -)", field="--name")
    if name in bundle.cameras and not options.force:
        raise InputError(
            f"camera {name!r} is already in the bundle (--force replaces it)",
            path=bundle_dir / BUNDLE_JSON,
        )
    robot = bundle.spec.robot
    expected = RobotSize.of_footprint(bundle.footprint, robot.height_m)
    with _work_folder(options.work) as work:
        summary = _pose(capture_dir, work, options)
        poses = read_poses(work / "poses.json")
        masks = read_masks(work / "masks", capture.camera, capture.frame_count)
    model = posed_model(poses)
    sil = Silhouettes(masks, capture.camera)
    try:
        size = measured_size(model, sil, silhouette_views(masks, HULL_VIEWS))
    except ValueError as exc:
        raise InputError(f"cannot be posed ({exc})", path=capture_dir) from None
    gaps = check_same_robot(capture_dir, size, expected, capture.robot_length_m)
    T_cam_floor = floor_pose(poses, {})
    stage_figures = {r.name: r.metrics for r in summary.stages}.get("poses", {})
    quality: dict[str, Any] = {
        "camera_height_m": round(model.camera_height, 4),
        "tilt_deg": round(float(np.degrees(model.tilt)), 3),
        "scale_from": "camera_height_m"
        if capture.camera_height_m is not None
        else "robot_length_m",
        "robot_measured": size.to_json(),
        "robot_bundle": expected.to_json(),
        "robot_gap_rel": gaps,
        **prism_iou(bundle.footprint, robot.height_m, capture.camera, poses, masks),
        "poses_path": stage_figures.get("path"),
        "frames_posed": len(poses),
        "perception": pose_errors(
            bundle, capture.camera, T_cam_floor, poses, capture.read_frames()
        ),
    }
    add_camera(
        bundle_dir,
        name,
        capture.camera,
        T_cam_floor,
        replace=options.force,
        metrics=quality,
        pose_error_px=quality["perception"]["pose_error_px"],
    )
    log.info("camera %s calibrated into %s: %s", name, bundle_dir, quality)
    entry = camera_entry(capture.camera, T_cam_floor, quality["perception"]["pose_error_px"])
    return Calibration(name, entry, quality)
