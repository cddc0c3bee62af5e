"""Glue between the daemon and `edge_runtime.planner`: one Planner per robot and camera.

Each camera has its own floor frame, so goals, drivable floors and planners are kept per
(robot, camera); the camera that controls a robot plans in its own frame. This module
only adapts config to the planner's types and its verdicts to stop reasons.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np

from edge_runtime.config import CameraConfig, GoalConfig, LimitsConfig, PlannerConfig
from edge_runtime.planner import DrivableFloor, Goal, Planner, PlannerParams, PlanResult
from edge_runtime.safety import StopReason
from nerfoot.errors import InputError
from nerfoot.formats.bundle import BundleCamera
from nerfoot.formats.site import Site
from nerfoot.geometry import Footprint, Pose2D
from nerfoot.geometry.types import Points2

log = logging.getLogger(__name__)

_REASONS = {
    "goal_reached": StopReason.GOAL_REACHED,
    "no_safe_trajectory": StopReason.NO_SAFE_PATH,
    "start_off_floor": StopReason.NO_SAFE_PATH,
}


def planner_params(config: PlannerConfig, fps: float) -> PlannerParams:
    """The planner's parameters from the config section; the control period is the
    camera's frame period unless `options.period_s` says otherwise."""
    values: dict[str, Any] = {
        "footprint": config.footprint,
        "horizon_s": config.horizon_s,
        "steps": config.steps,
        "n_v": config.n_v,
        "n_w": config.n_w,
        "margin_m": config.margin_m,
        "period_s": 1.0 / fps,
    }
    values.update(config.options)
    try:
        return PlannerParams.from_mapping(values)
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), field="planner.options") from None


def build_floor(config: CameraConfig, calib: BundleCamera) -> DrivableFloor:
    """The camera's DrivableFloor from its polygons or mask image."""
    f = config.floor
    if f.mask is None:
        return DrivableFloor.from_polygons(f.polygons, resolution=f.grid_resolution)
    mask = cv2.imread(str(f.mask), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise InputError("cannot read the mask image", path=f.mask, field="floor.mask")
    if f.mask_frame == "floor":
        return DrivableFloor.from_floor_mask(
            mask, f.mask_origin, f.mask_resolution, resolution=f.grid_resolution
        )
    cam = calib.camera
    if mask.shape != (cam.height, cam.width):
        cam = cam.resized(mask.shape[1], mask.shape[0])
    return DrivableFloor.from_image_mask(mask, cam, calib.T_cam_floor, resolution=f.grid_resolution)


UNMEASURED_POSE_ERROR_PX = 1.0
"""The pose error assumed where neither the config nor the bundle gives one: the outline is
traced on logits resized to camera pixels, so even a perfect segmenter places it within
about a pixel. A trained segmenter does worse on views unlike its training, several pixels
(docs/planner.md), which is why `nerfoot calibrate` measures it."""


def pose_error_px(config: CameraConfig, calib: BundleCamera) -> float:
    """The pose error (image pixels) a camera's floor allows for: the config's, else the
    bundle's measurement, else `UNMEASURED_POSE_ERROR_PX`."""
    if config.pose_error_px is not None:
        return config.pose_error_px
    if calib.pose_error_px is not None:
        return calib.pose_error_px
    log.warning(
        "calibration %s has no measured pose error: assuming %.1f px (nerfoot calibrate "
        "measures it)",
        calib.name,
        UNMEASURED_POSE_ERROR_PX,
    )
    return UNMEASURED_POSE_ERROR_PX


def seen_floor(config: CameraConfig, calib: BundleCamera) -> DrivableFloor:
    """A camera's drivable floor as the planner checks it: `build_floor`, with room for the
    floor the robot's pose error in this camera spans at each place
    (`DrivableFloor.allowing`)."""
    return build_floor(config, calib).allowing(
        calib.camera, calib.T_cam_floor, pose_error_px(config, calib)
    )


class Planning:
    """Planners, goals and floors of every (robot, camera)."""

    def __init__(self, config: PlannerConfig, footprint: Footprint, robot_height: float) -> None:
        self.config = config
        self.footprint = footprint
        self.robot_height = robot_height
        self._planners: dict[tuple[str, str], Planner] = {}
        self._goals: dict[tuple[str, str], Goal] = {}

    def floor(self, config: CameraConfig, calib: BundleCamera) -> DrivableFloor:
        """A camera's drivable floor as checked (`seen_floor`; built once per bundle)."""
        return seen_floor(config, calib)

    def add_camera(self, rid: str, name: str, config: CameraConfig, calib: BundleCamera) -> None:
        """Make the planner of robot `rid` in camera `name`'s floor frame."""
        self._planners[(rid, name)] = Planner(
            self.footprint,
            planner_params(self.config, config.fps),
            camera=calib.camera,
            T_cam_floor=calib.T_cam_floor,
            robot_height=self.robot_height,
        )

    def set_goal(self, rid: str, camera: str, goal: GoalConfig | Goal) -> None:
        """Set robot `rid`'s goal in `camera`'s floor frame."""
        self._goals[(rid, camera)] = goal if isinstance(goal, Goal) else Goal.from_config(goal)
        planner = self._planners.get((rid, camera))
        if planner is not None:
            planner.reset()

    def adopt_goals(self, other: Planning) -> None:
        """Take every goal `other` holds (a reloaded bundle keeps the robots' goals)."""
        for (rid, camera), goal in other._goals.items():
            self.set_goal(rid, camera, goal)

    def clear_goals(self, rid: str) -> None:
        """Drop every goal of robot `rid` (after an e-stop reset it waits for a new one)."""
        for key in [k for k in self._goals if k[0] == rid]:
            del self._goals[key]

    def goal_from_message(
        self, rid: str, msg: Any, cameras: set[str], site: Site | None = None
    ) -> str | None:
        """A goal from zenoh; returns why it was refused, or None. A site-frame goal is
        carried into the floor frame of each of the robot's cameras that `site` holds."""
        try:
            goal = Goal.from_json(msg, source=f"nerfoot/{rid}/goal")
        except InputError as exc:
            return str(exc)
        if goal.frame == "site":
            return self._site_goal(rid, goal, site)
        if goal.camera not in cameras:
            return f"unknown camera {goal.camera!r}"
        self.set_goal(rid, goal.camera, goal)
        log.info(
            "robot %s: new goal in %s: %s",
            rid,
            goal.camera,
            goal.waypoints,
            extra={"robot": rid, "camera": goal.camera},
        )
        return None

    def _site_goal(self, rid: str, goal: Goal, site: Site | None) -> str | None:
        """Set a site-frame goal in every registered camera of `rid`, in place of all its
        goals (an older one left in an unregistered camera would drive it elsewhere after a
        handover); why not, or None."""
        if site is None:
            return "a site-frame goal needs the gateway's site file (docs/site.md)"
        watching = sorted(cam for r, cam in self._planners if r == rid and cam in site.cameras)
        if not watching:
            return "none of the robot's cameras is in the site file"
        self.clear_goals(rid)
        for cam in watching:
            self.set_goal(rid, cam, goal.carried(site.cameras[cam].T_site_floor.inverse(), cam))
        log.info(
            "robot %s: new site goal %s, in %s",
            rid,
            goal.waypoints,
            ", ".join(watching),
            extra={"robot": rid},
        )
        return None

    def goal_json(self, rid: str, camera: str) -> dict[str, Any] | None:
        """The goal of `rid` in `camera` as JSON (None if none)."""
        goal = self._goals.get((rid, camera))
        return goal.to_json() if goal else None

    def decide(
        self,
        rid: str,
        camera: str,
        *,
        floor: DrivableFloor,
        pose: Pose2D,
        velocity: tuple[float, float],
        limits: LimitsConfig,
    ) -> tuple[StopReason | None, tuple[float, float] | None, PlanResult | None]:
        """(stop reason or None, command or None, the plan for the live view)."""
        goal = self._goals.get((rid, camera))
        planner = self._planners.get((rid, camera))
        if goal is None or planner is None:
            return StopReason.NO_GOAL, None, None
        result = planner.plan(pose, velocity, goal, floor, limits)
        if result.command is None:
            return _REASONS.get(result.reason, StopReason.NO_SAFE_PATH), None, result
        return None, result.command, result

    @staticmethod
    def arcs(result: PlanResult) -> Iterator[tuple[Points2, bool, bool]]:
        """Each candidate's path on the floor, whether it is safe, whether it was chosen."""
        for i, path in enumerate(result.candidates):
            yield np.asarray(path[:, :2]), bool(result.safe[i]), i == result.chosen
