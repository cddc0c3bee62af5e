"""The safety supervisor: when to send a stop command instead of a velocity, and the limits.

Small and pure on purpose (separately tested): the daemon gathers the facts, `check`
names the first reason to stop, `Limiter` clamps every velocity it sends. A stop is a
command (never silence), re-sent while the reason lasts, and logged when it starts.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from enum import StrEnum

from edge_runtime.config import LimitsConfig, SafetyConfig

log = logging.getLogger(__name__)


class StopReason(StrEnum):
    """Why a robot was sent a stop (also the `reason` label of the stops metric)."""

    BUNDLE_INVALID = "bundle_invalid"
    ESTOP = "estop"
    TRANSPORT_ERROR = "transport_error"
    ROBOT_REJECTS = "robot_rejects"
    """the robot's signed status shows it refusing this gateway's frames"""
    LINK_DELAY = "link_delay"
    """the robot has not acknowledged this gateway's frames within safety.ack_timeout_ms"""
    NOT_READY = "not_ready"
    STALE_FRAME = "stale_frame"
    INFERENCE_OVERRUN = "inference_overrun"
    LOST_TRACK = "lost_track"
    TENTATIVE_TRACK = "tentative_track"
    """a new track (first sight, or after a camera gap) not yet confirmed by agreeing frames"""
    LOW_CONFIDENCE = "low_confidence"
    MOTION_MISMATCH = "motion_mismatch"
    """the footprint's motion contradicts what the robot was commanded"""
    NO_SAFE_PATH = "no_safe_path"
    NO_GOAL = "no_goal"
    GOAL_REACHED = "goal_reached"
    SHUTDOWN = "shutdown"


@dataclass(frozen=True)
class Facts:
    """What the daemon knows about one robot at time `now` (monotonic seconds)."""

    now: float
    bundle_ok: bool
    ready: bool
    estop: bool
    transport_ok: bool
    frame_t: float | None
    """capture time of the newest processed frame of the controlling camera"""
    inference_s: float | None
    """inference time of that frame"""
    track_t: float | None
    """time of the track's last accepted measurement"""
    confidence: float
    track_tentative: bool = False
    """the track is new and not yet confirmed (`Tracker.confirmed`)"""
    robot_rejects: bool = False
    """the robot's signed status shows it refusing this gateway's frames"""
    link_delay: bool = False
    """frames left unacknowledged past safety.ack_timeout_ms (robot_rejects not shown)"""
    motion_mismatch: bool = False
    """the footprint's motion contradicts the commanded motion (`edge_runtime.motion`)"""


def _older_than(now: float, t: float | None, limit_s: float) -> bool:
    """Whether `t` is missing, not finite, or more than `limit_s` before `now` (written so
    that NaN counts as too old: a NaN comparison is always False)."""
    return t is None or not math.isfinite(t) or not now - t <= limit_s


class SafetySupervisor:
    """Maps facts to the first reason to stop (None = the planner may drive)."""

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config

    def check(self, f: Facts) -> StopReason | None:
        """The most important reason to stop now, or None."""
        c = self.config
        checks = (
            (f.estop, StopReason.ESTOP),  # first: an e-stop is never reported as anything else
            (not f.bundle_ok, StopReason.BUNDLE_INVALID),
            (not f.transport_ok, StopReason.TRANSPORT_ERROR),
            (f.robot_rejects, StopReason.ROBOT_REJECTS),
            (f.link_delay, StopReason.LINK_DELAY),
            (not f.ready, StopReason.NOT_READY),
            (_older_than(f.now, f.frame_t, c.frame_budget_ms / 1e3), StopReason.STALE_FRAME),
            (
                f.inference_s is not None and not f.inference_s * 1e3 <= c.inference_budget_ms,
                StopReason.INFERENCE_OVERRUN,
            ),
            (_older_than(f.now, f.track_t, c.track_loss_s), StopReason.LOST_TRACK),
            (f.track_tentative, StopReason.TENTATIVE_TRACK),
            (not f.confidence >= c.min_confidence, StopReason.LOW_CONFIDENCE),  # NaN: stop
            (f.motion_mismatch, StopReason.MOTION_MISMATCH),
        )
        return next((reason for failed, reason in checks if failed), None)


class Limiter:
    """Velocity and acceleration limits, applied to every command before it is sent."""

    def __init__(self, limits: LimitsConfig) -> None:
        self.limits = limits

    def apply(
        self, v: float, w: float, prev: tuple[float, float], dt: float
    ) -> tuple[float, float]:
        """(v, w) clamped to the speed limits (v to [v_min, v_max]) and to what the
        acceleration limits allow from `prev` in `dt` seconds (those win: a robot moving
        faster is slowed at a_max, never stepped); NaN becomes 0."""
        lim = self.limits
        v = 0.0 if not math.isfinite(v) else v
        w = 0.0 if not math.isfinite(w) else w
        dt = max(dt, 0.0)
        dv, dw = lim.a_max * dt, lim.alpha_max * dt
        v = min(max(v, prev[0] - dv, lim.v_min), prev[0] + dv, lim.v_max)
        w = min(max(w, prev[1] - dw, -lim.w_max), prev[1] + dw, lim.w_max)
        return v, w
