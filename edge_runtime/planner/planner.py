"""The planner: dynamic-window candidates, each swept and checked, scored, one chosen.

One `Planner` per robot: it remembers which waypoint of the current goal it is driving to.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from edge_runtime.planner.boxcheck import BoxChecker
from edge_runtime.planner.floor import DrivableFloor
from edge_runtime.planner.goals import Goal, GoalFollower, Point
from edge_runtime.planner.kinematics import (
    Substeps,
    Sweep,
    brake_time,
    clamp_velocity,
    dynamic_window,
    sweep,
)
from edge_runtime.planner.params import FootprintMode, Limits, PlannerParams
from edge_runtime.planner.sweepcheck import SweepChecker
from nerfoot.geometry import Camera, Footprint, Pose2D
from nerfoot.geometry.motion import VelocityLimits
from nerfoot.geometry.types import Mat4

log = logging.getLogger(__name__)

F64 = npt.NDArray[np.float64]
Reason = Literal["ok", "goal_reached", "no_safe_trajectory", "start_off_floor"]


@dataclass(frozen=True)
class PlanResult:
    """What the planner decided and why; `command` None means stop (see `reason`)."""

    command: tuple[float, float] | None
    """(v m/s, w rad/s) to send, within the limits; None = send a stop."""
    reason: Reason
    candidates: F64
    """(N, steps + 1, 3) checked poses (x, y, yaw) along each candidate."""
    velocities: F64
    """(N, 2) each candidate's command (v, w); the last one is the stop candidate."""
    safe: npt.NDArray[np.bool_]
    """(N,) whether each candidate's swept footprint (or image box) stays on drivable floor."""
    scores: F64
    """(N,) score, -inf where unsafe."""
    clearance: F64
    """(N,) lower bound of each swept footprint's distance to forbidden floor (NaN in box mode)."""
    chosen: int | None
    """Index of the chosen candidate, None when stopping."""
    min_clearance: float
    """`clearance` of the chosen candidate (NaN when none or in box mode)."""
    target: Point | None
    """The waypoint being driven to."""
    sweep: Sweep | None
    """The fine trajectories that were checked (sub-steps of constant velocity)."""
    mode: FootprintMode
    lookups: int
    """Grid lookups the footprint check made (its cost)."""

    @property
    def stop_index(self) -> int:
        """Index of the stop candidate (always present, always last)."""
        return len(self.velocities) - 1

    def after_period(self, index: int | None = None) -> tuple[Pose2D, tuple[float, float]]:
        """The modelled pose and velocity one control period after following candidate
        `index` (default: the chosen one, or the stop candidate when stopping)."""
        if self.sweep is None:
            raise ValueError("no candidates were made (the goal is reached)")
        i = (
            (self.chosen if self.chosen is not None else self.stop_index)
            if index is None
            else index
        )
        x, y, yaw = self.sweep.poses[i, self.sweep.ramp]
        return Pose2D(float(x), float(y), float(yaw)), (
            float(self.velocities[i, 0]),
            float(self.velocities[i, 1]),
        )


class Planner:
    """Plans one robot's next command on one camera's drivable floor.

    `camera`, `T_cam_floor` and `robot_height` are needed for the box mode only.
    """

    def __init__(
        self,
        footprint: Footprint,
        params: PlannerParams | None = None,
        camera: Camera | None = None,
        T_cam_floor: Mat4 | None = None,
        robot_height: float | None = None,
    ) -> None:
        self.footprint = footprint
        self.params = params or PlannerParams()
        self.radius = float(np.max(np.linalg.norm(footprint.points, axis=1)))
        self._checkers: dict[float, SweepChecker] = {}
        self._box: BoxChecker | None = None
        if self.params.footprint == "box":
            if camera is None or T_cam_floor is None or robot_height is None:
                raise ValueError("the box mode needs camera, T_cam_floor and robot_height")
            self._box = BoxChecker(footprint, robot_height, camera, T_cam_floor)
        self._follower: GoalFollower | None = None

    def reset(self) -> None:
        """Forget waypoint progress (the next goal starts at its first waypoint)."""
        self._follower = None

    def candidates(
        self, pose: Pose2D, velocity: tuple[float, float], limits: VelocityLimits
    ) -> tuple[F64, Sweep]:
        """The candidate commands (N, 2) and their checked trajectories, stop candidate last."""
        lim = Limits.of(limits)
        p = self.params
        v0, w0 = clamp_velocity(velocity[0], velocity[1], lim)
        v1, w1, hold = dynamic_window(v0, w0, lim, period_s=p.period_s, n_v=p.n_v, n_w=p.n_w)
        sub = Substeps.split(p.steps, lim, p.period_s, p.horizon_s)
        trajectories = sweep(
            pose,
            v0,
            w0,
            v1=v1,
            w1=w1,
            hold=hold,
            limits=lim,
            period_s=p.period_s,
            horizon_s=p.horizon_s,
            sub=sub,
        )
        return np.stack([v1, w1], axis=1), trajectories

    def plan(
        self,
        pose: Pose2D,
        velocity: tuple[float, float],
        goal: Goal,
        floor: DrivableFloor,
        limits: VelocityLimits,
    ) -> PlanResult:
        """The next command for a robot at `pose` moving at `velocity` (v, w): the best safe
        candidate, or None (stop) when the goal is reached or nothing is safe."""
        if self._follower is None or self._follower.goal != goal:
            self._follower = GoalFollower(goal)
        follower = self._follower
        if follower.update(pose):
            return self._empty("goal_reached", follower.target)
        lim = Limits.of(limits)
        vel, trajectories = self.candidates(pose, velocity, lim)
        n = len(vel)
        lookups = 0
        if self._box is not None:
            drivable = floor.image_mask(self._box.camera, self._box.T_cam_floor)
            safe = self._box.check(trajectories.poses, drivable, floor.pose_error_px).safe
            clearance = np.full(n, np.nan)
            start_ok = True
        else:
            start_ok = floor.contains(self.footprint.at(pose))
            checked = self._checker(floor).check(
                floor, trajectories.poses, self._motion(trajectories), self.params.margin_m
            )
            safe = checked.safe & start_ok
            clearance, lookups = checked.clearance, checked.lookups
        scores = np.where(
            safe,
            self._score(
                pose, vel, velocity, t=trajectories, clearance=clearance, follower=follower, lim=lim
            ),
            -np.inf,
        )
        best = int(np.argmax(scores)) if safe.any() else None
        reason: Reason = "ok"
        if best is None:
            reason = "start_off_floor" if not start_ok else "no_safe_trajectory"
            log.debug("no safe candidate at %s: %s", pose, reason)
        return PlanResult(
            command=None if best is None else (float(vel[best, 0]), float(vel[best, 1])),
            reason=reason,
            candidates=trajectories.poses,
            velocities=vel,
            safe=safe,
            scores=scores,
            clearance=clearance,
            chosen=best,
            min_clearance=math.nan if best is None else float(clearance[best]),
            target=follower.target,
            sweep=trajectories,
            mode=self.params.footprint,
            lookups=lookups,
        )

    def _checker(self, floor: DrivableFloor) -> SweepChecker:
        checker = self._checkers.get(floor.resolution)
        if checker is None:
            checker = SweepChecker(self.footprint, floor.resolution)
            self._checkers[floor.resolution] = checker
        return checker

    def _motion(self, t: Sweep) -> F64:
        """Largest displacement of any footprint point in each sub-step (arc of constant v, w)."""
        out: F64 = (np.abs(t.v) + np.abs(t.w) * self.radius) * t.dt
        return out

    def _score(
        self,
        pose: Pose2D,
        vel: F64,
        velocity: tuple[float, float],
        *,
        t: Sweep,
        clearance: F64,
        follower: GoalFollower,
        lim: Limits,
    ) -> F64:
        p = self.params
        tx, ty = follower.target
        end = t.poses[:, -1]
        d0 = math.hypot(pose.x - tx, pose.y - ty)
        d1 = np.hypot(end[:, 0] - tx, end[:, 1] - ty)
        goal_yaw = follower.goal.yaw if follower.is_final else None
        if goal_yaw is not None and d0 <= follower.goal.tolerance_m:
            # at the goal position: turn to the goal heading without drifting off it
            e0 = abs(_wrap(pose.yaw - goal_yaw))
            e1 = np.abs(_wrap(end[:, 2] - goal_yaw))
            progress = (d0 - d1) + p.yaw_weight_m * (e0 - e1)
            heading = np.zeros(len(vel))
        else:
            # progress in time to the waypoint (turn to it, then drive), as metres at v_max: a
            # radian less to turn is worth v_max / w_max. Distance alone scores turning in place
            # as no progress, and a stopped robot facing away from its goal never turned round.
            tol = follower.goal.tolerance_m
            e0 = _wrap(math.atan2(ty - pose.y, tx - pose.x) - pose.yaw)
            e1 = _wrap(np.arctan2(ty - end[:, 1], tx - end[:, 0]) - end[:, 2])
            turned = _misalignment(e0, d0, tol) - _misalignment(e1, d1, tol)
            progress = (d0 - d1) + lim.v_max / lim.w_max * turned
            heading = np.where(d1 <= tol, 1.0, 0.5 * (1.0 + np.cos(e1)))
        reach = lim.v_max * (p.period_s + p.horizon_s + float(brake_time(lim.v_max, 0.0, lim)))
        clear = np.nan_to_num(
            np.clip(clearance, 0.0, p.clearance_cap_m) / p.clearance_cap_m, nan=0.0
        )
        v0, w0 = clamp_velocity(velocity[0], velocity[1], lim)
        smooth = 1.0 - 0.5 * (
            np.abs(vel[:, 0] - v0) / (lim.a_max * p.period_s)
            + np.abs(vel[:, 1] - w0) / (lim.alpha_max * p.period_s)
        )
        score: F64 = (
            p.w_progress * progress / reach
            + p.w_heading * heading
            + p.w_clearance * clear
            + p.w_smooth * smooth
        )
        return score

    def _empty(self, reason: Reason, target: Point) -> PlanResult:
        return PlanResult(
            command=None,
            reason=reason,
            candidates=np.zeros((0, self.params.steps + 1, 3)),
            velocities=np.zeros((0, 2)),
            safe=np.zeros(0, bool),
            scores=np.zeros(0),
            clearance=np.zeros(0),
            chosen=None,
            min_clearance=math.nan,
            target=target,
            sweep=None,
            mode=self.params.footprint,
            lookups=0,
        )


def _misalignment(error: F64 | float, distance: F64 | float, tol: float) -> F64:
    """How far (radians) a robot at `distance` from the waypoint, `error` off its bearing,
    must still turn to head into the tolerance disc: |error| less the disc's half-angle."""
    half = np.arcsin(np.minimum(1.0, tol / np.maximum(distance, 1e-12)))
    out: F64 = np.maximum(0.0, np.abs(error) - half)
    return out


def _wrap(a: F64 | float) -> F64:
    out: F64 = (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
    return out
