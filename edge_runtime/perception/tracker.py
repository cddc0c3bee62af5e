"""Per-robot, per-camera constant-velocity tracker with gating, confirmation and loss.

An alpha-beta filter on (x, y, yaw): cheap, predictable, and enough at camera rates; a
measurement farther from the prediction than the gate is rejected (a wrong component or
a wrong half-turn must not teleport the robot), and a track unseen for `loss_s` is lost.
A measurement with a non-finite pose, time or confidence is rejected too: NaN fails every
gate comparison, so it would otherwise pass and keep a track alive forever.

A track starts *tentative* and is *confirmed* after `confirm_hits` measurements in a row
that agree with each other (SORT's `min_hits`); only a confirmed track may drive the
robot. While tentative it gives no heading hint, so each fit takes the segmenter's own
heading and a half-turn flip cannot confirm itself, and a measurement outside its gate
starts the track afresh from that measurement (the first one may have been the wrong
one). `suspend` makes a track tentative again with its velocity forgotten: the daemon
calls it when the camera went stale and the robot was stopped, since extrapolating the old
velocity across the gap would place the robot where it never drove (issue 31's soak
contact after a camera reconnect).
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

    def __init__(self, gate_m: float, loss_s: float, *, confirm_hits: int) -> None:
        self.gate_m = gate_m
        self.loss_s = loss_s
        self.confirm_hits = confirm_hits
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
            if not self.confirmed():
                self.track = Track(pose, 0.0, 0.0, 0.0, t, confidence)
                return True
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

    def suspend(self) -> None:
        """Back to tentative, standing still where last seen: the robot was stopped while
        the camera showed nothing new, so neither its velocity nor its pose is vouched for."""
        if self.track is not None:
            self.track.vx = self.track.vy = self.track.w = 0.0
            self.track.hits = 0

    def confirmed(self) -> bool:
        """Whether the track has enough agreeing measurements to drive the robot on."""
        return self.track is not None and self.track.hits >= self.confirm_hits

    def alive(self, now: float) -> bool:
        """Whether the track exists and was updated within the loss timeout."""
        return self.track is not None and now - self.track.t <= self.loss_s

    def predicted_yaw(self, t: float) -> float | None:
        """The predicted yaw at `t` for a live, confirmed track (a hint for the pose fit)."""
        if self.track is None or not (self.alive(t) and self.confirmed()):
            return None
        return self.track.predict(t).yaw
