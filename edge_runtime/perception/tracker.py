"""Per-robot, per-camera constant-velocity tracker with gating and loss after a timeout.

An alpha-beta filter on (x, y, yaw): cheap, predictable, and enough at camera rates; a
measurement farther from the prediction than the gate is rejected (a wrong component or
a wrong half-turn must not teleport the robot), and a track unseen for `loss_s` is lost.
A measurement with a non-finite pose, time or confidence is rejected too: NaN fails every
gate comparison, so it would otherwise pass and keep a track alive forever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from nerfoot.geometry import Pose2D

_ALPHA = 0.7
_BETA = 0.3
_YAW_GATE = math.radians(60.0)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class Track:
    """A robot's filtered pose and velocity in one camera's floor frame."""

    pose: Pose2D
    vx: float
    vy: float
    w: float
    t: float
    confidence: float
    hits: int = 1
    rejected: int = 0

    def predict(self, t: float) -> Pose2D:
        """The pose extrapolated to time `t` at constant velocity."""
        dt = t - self.t
        p = self.pose
        return Pose2D(p.x + self.vx * dt, p.y + self.vy * dt, _wrap(p.yaw + self.w * dt))


class Tracker:
    """Tracks one robot in one camera's floor frame."""

    def __init__(self, gate_m: float, loss_s: float) -> None:
        self.gate_m = gate_m
        self.loss_s = loss_s
        self.track: Track | None = None

    def update(self, pose: Pose2D, t: float, confidence: float) -> bool:
        """Feed a measurement; False when it was gated out or is not finite."""
        tr = self.track
        if not all(math.isfinite(a) for a in (pose.x, pose.y, pose.yaw, t, confidence)):
            if tr is not None:
                tr.rejected += 1
            return False
        if tr is None or t - tr.t > self.loss_s:
            self.track = Track(pose, 0.0, 0.0, 0.0, t, confidence)
            return True
        dt = max(t - tr.t, 1e-3)
        pred = tr.predict(t)
        rx, ry = pose.x - pred.x, pose.y - pred.y
        ryaw = _wrap(pose.yaw - pred.yaw)
        if math.hypot(rx, ry) > self.gate_m or abs(ryaw) > _YAW_GATE:
            tr.rejected += 1
            return False
        tr.pose = Pose2D(
            pred.x + _ALPHA * rx, pred.y + _ALPHA * ry, _wrap(pred.yaw + _ALPHA * ryaw)
        )
        tr.vx += _BETA * rx / dt
        tr.vy += _BETA * ry / dt
        tr.w += _BETA * ryaw / dt
        tr.t = t
        tr.confidence = confidence
        tr.hits += 1
        return True

    def alive(self, now: float) -> bool:
        """Whether the track exists and was updated within the loss timeout."""
        return self.track is not None and now - self.track.t <= self.loss_s

    def predicted_yaw(self, t: float) -> float | None:
        """The predicted yaw at `t` for a live track (a hint for the pose fit)."""
        return self.track.predict(t).yaw if self.alive(t) and self.track else None
