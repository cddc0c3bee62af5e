"""Does the footprint move the way the robot was commanded? (`motion_mismatch`)

A frozen picture, a robot whose wheels slip or that ignores its commands, a robot pushed or
driven by someone else, a track that follows the wrong thing: each shows as a footprint
whose motion contradicts the commands sent. Both motions are checked, travel along the
heading against the linear speeds and turn against the angular ones, each with two bounds
on what the robot can have done between two observations `T` seconds apart, from the
commands in force in that interval widened by the latency (commands act up to `latency_s`
before the frames that show them) and, for the upper bound, by the time the robot may
take to shed its speed (`v_max / a_max`, `w_max / alpha_max`):

- *not shown*: the commands never fell below `lo` (same sign) but the robot moved less
  than `SHOWN_FRACTION * lo * T` minus the noise allowance (twice the per-pose bound:
  each end may be off by it). Judged over the shortest recent interval in which that
  expected motion reaches its threshold (`MIN_TRAVEL_FRACTION` of the robot's size,
  `MIN_TURN_RAD`), so a fast robot is judged fast and a slow one over a longer window (at
  most `window_s`).
- *contradicted*: the robot moved more than `OVERSPEED * hi * T` plus the allowance, `hi`
  the fastest command in the widened interval (over `window_s`); this catches a robot
  that moves or turns while it is sent stops.

Sizes are relative to the footprint's extent (its longest side), so the check scales with
the robot. Travel is the chord between the two poses projected on their mean heading (for
a unicycle arc that is the chord's own direction); travel intervals stop where the heading
turned more than `MAX_TURN_RAD`, where a chord says little about the arc. Pure and
clock-free: the daemon feeds commands and observations with their times.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from nerfoot.geometry import Pose2D

SHOWN_FRACTION = 0.5
"""a commanded robot must show at least half of its least expected motion: absorbs wheel
slip, a robot accelerating slower than the gateway's limiter and the pose fit's scale error"""
MIN_TRAVEL_FRACTION = 0.4
"""judge travel once the commands should have moved the robot by 40 % of its size: half of
that is well above the noise allowance (24 %), so noise alone never fires it, and a robot
at 0.5 m/s with a 0.7 m footprint is judged after ~0.6 s"""
POSE_NOISE_FRACTION = 0.06
"""bound on one pose's position error, as a fraction of the robot's size (measured at
2.6 % at most, 0.6 % median, on the synthetic bundle at 640x480 while driving; 6 % leaves
room for real cameras)"""
MIN_TURN_RAD = 1.2
"""judge turning once the commands should have turned the robot by 1.2 rad (69 deg): half
of it is above the noise allowance (0.4 rad); 0.8 s at 1.5 rad/s"""
YAW_NOISE_RAD = 0.2
"""bound on one pose's heading error (measured at 0.13 rad at most, 0.02 median, on the
synthetic bundle while turning at up to 1.5 rad/s)"""
OVERSPEED = 1.5
"""a robot may move half as far again as its fastest command allows (odometry scale, the
pose fit's scale error) before its motion contradicts the command"""
MAX_TURN_RAD = math.pi / 2
"""beyond a quarter turn the chord is under 90 % of the arc: travel intervals stop there"""
MIN_OBSERVATIONS = 3
"""never judged on fewer poses (two noisy points say little)"""


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _travel(a: Pose2D, b: Pose2D) -> float:
    """Signed travel from `a` to `b` along their mean heading."""
    mean_yaw = a.yaw + 0.5 * _turn(a, b)
    return (b.x - a.x) * math.cos(mean_yaw) + (b.y - a.y) * math.sin(mean_yaw)


def _turn(a: Pose2D, b: Pose2D) -> float:
    """Signed turn from `a` to `b` (under half a turn). Each heading is wrapped first: two
    finite headings near the float limit differ by infinity, which has no sine."""
    return _wrap(_wrap(b.yaw) - _wrap(a.yaw))


@dataclass(frozen=True)
class _Motion:
    """One kind of motion: which command it follows and how the poses show it."""

    index: int
    """0: linear speed, 1: angular speed, in the command history"""
    threshold: float
    """least expected motion worth judging (m or rad)"""
    noise: float
    """allowance on what two poses show (m or rad)"""
    stop_time_s: float
    shown: Callable[[Pose2D, Pose2D], float]
    """signed motion between two poses"""
    size: Callable[[Pose2D, Pose2D], float]
    """unsigned motion between two poses (any direction)"""
    max_turn_rad: float


class MotionCheck:
    """Compares one robot's observed footprint poses (one camera's floor frame) with the
    speeds it was sent; `mismatch` says whether they contradict each other."""

    def __init__(
        self,
        extent_m: float,
        *,
        v_max: float,
        a_max: float,
        w_max: float,
        alpha_max: float,
        window_s: float,
        latency_s: float,
    ) -> None:
        self.extent_m = extent_m
        self.window_s = window_s
        self.latency_s = latency_s
        self._motions = (
            _Motion(
                0,
                MIN_TRAVEL_FRACTION * extent_m,
                2.0 * POSE_NOISE_FRACTION * extent_m,
                v_max / a_max,
                _travel,
                lambda a, b: math.hypot(b.x - a.x, b.y - a.y),
                MAX_TURN_RAD,
            ),
            _Motion(
                1,
                MIN_TURN_RAD,
                2.0 * YAW_NOISE_RAD,
                w_max / alpha_max,
                _turn,
                lambda a, b: abs(_turn(a, b)),
                math.inf,
            ),
        )
        self._keep_s = window_s + latency_s + max(m.stop_time_s for m in self._motions)
        # plain lists, searched with bisect on every observation: a deque would be copied
        # to a list for each search; the head is cut once per command instead
        self._cmd_t: list[float] = []
        self._cmd: list[tuple[float, float]] = []
        self._obs: deque[tuple[float, Pose2D]] = deque()
        self.fired_t: float | None = None
        """when the check last found a mismatch"""

    def reset(self) -> None:
        """Forget the observations (another camera, another floor frame, or a new track)."""
        self._obs.clear()

    def command(self, t: float, v: float, w: float) -> None:
        """The speeds (m/s, rad/s) sent at time `t` (0, 0 for any stop)."""
        self._cmd_t.append(t)
        self._cmd.append((v, w))
        # keep the last command older than the horizon: it was in force at its start
        cut = bisect.bisect_left(self._cmd_t, t - self._keep_s) - 1
        if cut > 0:
            del self._cmd_t[:cut], self._cmd[:cut]

    def observe(self, t: float, pose: Pose2D) -> None:
        """An accepted footprint pose seen in a frame read at time `t`."""
        if not all(math.isfinite(a) for a in (t, pose.x, pose.y, pose.yaw)):
            return
        self._obs.append((t, pose))
        while self._obs and self._obs[0][0] < t - self.window_s:
            self._obs.popleft()

    def _speeds(self, t0: float, t1: float, index: int) -> list[float]:
        """Commanded speeds in force at some time in [t0, t1]; before the first command the
        robot was sent nothing, so it stood still (0)."""
        start = bisect.bisect_right(self._cmd_t, t0) - 1
        end = bisect.bisect_right(self._cmd_t, t1)
        speeds = [c[index] for c in self._cmd[max(start, 0) : end]]
        return [0.0, *speeds] if start < 0 else speeds

    def mismatch(self, now: float) -> bool:
        """Whether the latest observations contradict the commands (records `fired_t`)."""
        found = len(self._obs) >= MIN_OBSERVATIONS and any(
            self._not_shown(m) or self._contradicted(m) for m in self._motions
        )
        if found:
            self.fired_t = now
        return found

    def holding(self, now: float) -> bool:
        """Whether a mismatch was found within the last window: the stop for it lasts that
        long, so a stuck robot retries once a window instead of twitching every frame."""
        return self.fired_t is not None and now - self.fired_t <= self.window_s

    def _not_shown(self, m: _Motion) -> bool:
        t1, p1 = self._obs[-1]
        for k, (t0, p0) in enumerate(reversed(self._obs)):
            if abs(_turn(p0, p1)) > m.max_turn_rad:
                return False
            speeds = self._speeds(t0 - self.latency_s, t1, m.index)
            if k + 1 < MIN_OBSERVATIONS:
                continue
            sign = math.copysign(1.0, speeds[-1])
            lo = min(sign * v for v in speeds)
            if lo <= 0.0:
                return False  # stopped or reversed in the interval: nothing to expect
            expected = lo * (t1 - t0)
            if expected >= m.threshold:
                return sign * m.shown(p0, p1) < SHOWN_FRACTION * expected - m.noise
        return False

    def _contradicted(self, m: _Motion) -> bool:
        (t0, p0), (t1, p1) = self._obs[0], self._obs[-1]
        if abs(_turn(p0, p1)) > m.max_turn_rad:
            return False
        hi = max(abs(v) for v in self._speeds(t0 - self.latency_s - m.stop_time_s, t1, m.index))
        return m.size(p0, p1) > OVERSPEED * hi * (t1 - t0) + m.noise
