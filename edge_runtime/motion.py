"""Does the footprint move the way the robot was commanded? (`motion_mismatch`)

A frozen picture, a robot whose wheels slip or that ignores its commands, a robot pushed or
driven by someone else, a track that follows the wrong thing: each shows as a footprint
whose motion contradicts the commands sent. Two bounds on the robot's travel along its
heading between two observations `T` seconds apart, from the linear speeds commanded in
that interval widened by the latency (commands act up to `latency_s` before the frames
that show them) and, for the upper bound, by the time the robot may take to shed its
speed (`v_max / a_max`):

- *not shown*: the commands never fell below `v_lo` (same sign) but the robot travelled
  less than `SHOWN_FRACTION * v_lo * T` minus the pose noise (twice the per-pose bound:
  each end of the chord may be off by it). Judged over the shortest
  recent interval in which that expected travel reaches `MIN_TRAVEL_FRACTION` of the
  robot's size, so a fast robot is judged fast and a crawling one over a longer window
  (at most `window_s`).
- *contradicted*: the robot travelled more than `OVERSPEED * v_hi * T` plus the pose
  noise, `v_hi` the fastest command in the widened interval (over `window_s`); this
  catches a robot that moves while it is sent stops.

Sizes are relative to the footprint's extent (its longest side), so the check scales with
the robot. Travel is the chord between the two poses projected on their mean heading (for
a unicycle arc that is the chord's own direction); intervals stop where the heading turned
more than `MAX_TURN_RAD`, where a chord says little about the arc. Rotation itself is not
checked. Pure and clock-free: the daemon feeds commands and observations with their times.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

from nerfoot.geometry import Pose2D

SHOWN_FRACTION = 0.5
"""a commanded robot must show at least half of its least expected travel: absorbs wheel
slip, a robot accelerating slower than the gateway's limiter and the pose fit's scale error"""
MIN_TRAVEL_FRACTION = 0.4
"""judge `not shown` once the commands should have moved the robot by 40 % of its size:
half of that is well above the noise allowance (24 %), so noise alone never fires it, and
a robot at 0.5 m/s with a 0.7 m footprint is judged after ~0.6 s"""
POSE_NOISE_FRACTION = 0.06
"""bound on one pose's position error, as a fraction of the robot's size (measured at
2.6 % at most, 0.6 % median, on the synthetic bundle at 640x480 while driving; 6 % leaves
room for real cameras)"""
OVERSPEED = 1.5
"""a robot may travel half as far again as its fastest command allows (odometry scale,
the pose fit's scale error) before its motion contradicts the command"""
MAX_TURN_RAD = math.pi / 2
"""beyond a quarter turn the chord is under 90 % of the arc: intervals stop there"""
MIN_OBSERVATIONS = 3
"""never judged on fewer poses (two noisy points say little)"""


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class MotionCheck:
    """Compares one robot's observed footprint poses (one camera's floor frame) with the
    linear speeds it was sent; `mismatch` says whether they contradict each other."""

    def __init__(
        self, extent_m: float, v_max: float, a_max: float, window_s: float, latency_s: float
    ) -> None:
        self.extent_m = extent_m
        self.window_s = window_s
        self.latency_s = latency_s
        self.stop_time_s = v_max / a_max
        self._keep_s = window_s + latency_s + self.stop_time_s
        self._cmd_t: deque[float] = deque()
        self._cmd_v: deque[float] = deque()
        self._obs: deque[tuple[float, Pose2D]] = deque()
        self.fired_t: float | None = None
        """when the check last found a mismatch"""

    @property
    def noise_m(self) -> float:
        """The noise allowance on a travel between two poses, metres (each may be off by
        the per-pose bound)."""
        return 2.0 * POSE_NOISE_FRACTION * self.extent_m

    def reset(self) -> None:
        """Forget the observations (another camera, another floor frame, or a new track)."""
        self._obs.clear()

    def command(self, t: float, v: float) -> None:
        """The linear speed `v` (m/s) sent at time `t` (0 for any stop)."""
        self._cmd_t.append(t)
        self._cmd_v.append(v)
        while len(self._cmd_t) > 1 and self._cmd_t[1] < t - self._keep_s:
            self._cmd_t.popleft()
            self._cmd_v.popleft()

    def observe(self, t: float, pose: Pose2D) -> None:
        """An accepted footprint pose seen in a frame read at time `t`."""
        if not all(math.isfinite(a) for a in (t, pose.x, pose.y, pose.yaw)):
            return
        self._obs.append((t, pose))
        while self._obs and self._obs[0][0] < t - self.window_s:
            self._obs.popleft()

    def _speeds(self, t0: float, t1: float) -> list[float]:
        """Commanded speeds in force at some time in [t0, t1]; before the first command the
        robot was sent nothing, so it stood still (0)."""
        times = list(self._cmd_t)
        start = bisect.bisect_right(times, t0) - 1
        end = bisect.bisect_right(times, t1)
        speeds = list(self._cmd_v)[max(start, 0) : end]
        return [0.0, *speeds] if start < 0 else speeds

    def _travel(self, a: Pose2D, b: Pose2D) -> float:
        mean_yaw = a.yaw + 0.5 * _wrap(b.yaw - a.yaw)
        return (b.x - a.x) * math.cos(mean_yaw) + (b.y - a.y) * math.sin(mean_yaw)

    def mismatch(self, now: float) -> bool:
        """Whether the latest observations contradict the commands (records `fired_t`)."""
        found = self._not_shown() or self._contradicted()
        if found:
            self.fired_t = now
        return found

    def holding(self, now: float) -> bool:
        """Whether a mismatch was found within the last window: the stop for it lasts that
        long, so a stuck robot retries once a window instead of twitching every frame."""
        return self.fired_t is not None and now - self.fired_t <= self.window_s

    def _not_shown(self) -> bool:
        if len(self._obs) < MIN_OBSERVATIONS:
            return False
        t1, p1 = self._obs[-1]
        for k, (t0, p0) in enumerate(reversed(self._obs)):
            if abs(_wrap(p1.yaw - p0.yaw)) > MAX_TURN_RAD:
                return False
            speeds = self._speeds(t0 - self.latency_s, t1)
            if not speeds or k + 1 < MIN_OBSERVATIONS:
                continue
            sign = math.copysign(1.0, speeds[-1])
            v_lo = min(sign * v for v in speeds)
            if v_lo <= 0.0:
                return False  # stopped or reversed in the interval: nothing to expect
            expected = v_lo * (t1 - t0)
            if expected >= MIN_TRAVEL_FRACTION * self.extent_m:
                shown = sign * self._travel(p0, p1)
                return shown < SHOWN_FRACTION * expected - self.noise_m
        return False

    def _contradicted(self) -> bool:
        if len(self._obs) < MIN_OBSERVATIONS:
            return False
        (t0, p0), (t1, p1) = self._obs[0], self._obs[-1]
        speeds = self._speeds(t0 - self.latency_s - self.stop_time_s, t1)
        if not speeds or abs(_wrap(p1.yaw - p0.yaw)) > MAX_TURN_RAD:
            return False
        v_hi = max(abs(v) for v in speeds)
        chord = math.hypot(p1.x - p0.x, p1.y - p0.y)
        return chord > OVERSPEED * v_hi * (t1 - t0) + self.noise_m
