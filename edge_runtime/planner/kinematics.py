"""Candidate velocities (the dynamic window) and their trajectories, all candidates at once.

Each candidate (v1, w1) is a velocity reachable within one control period. Its trajectory
has three phases, each cut into sub-steps of constant velocity (so the motion is exactly a
chain of circular arcs, which the checker's margins are computed for):
1. ramp: velocity goes linearly from the current (v0, w0) to (v1, w1) over `period_s`;
2. hold: (v1, w1) for `horizon_s` (0 for the stop candidate);
3. brake: v and w fall linearly to zero together, as fast as the limits allow (in sub-steps
   of equal distance), which keeps the curvature: the path of "brake now" from any point of
   phases 2-3 is a prefix of the path already checked, so the stop candidate of the next
   plan stays on checked floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from edge_runtime.planner.params import Limits
from nerfoot.geometry import Pose2D
from nerfoot.geometry.motion import integrate

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Substeps:
    """Sub-step counts of the three phases (the same for every candidate)."""

    ramp: int
    hold: int
    brake: int

    @property
    def total(self) -> int:
        """Sub-steps in all (poses = total + 1)."""
        return self.ramp + self.hold + self.brake

    @classmethod
    def split(cls, steps: int, limits: Limits, period_s: float, horizon_s: float) -> Substeps:
        """`steps` sub-steps shared by the phases in proportion to how far the robot can move
        in each at its limits (at least one each)."""
        v = max(limits.v_max, -limits.v_min)
        brake_s = float(brake_time(v, limits.w_max, limits))
        weights = np.array([period_s, horizon_s, 0.5 * brake_s])
        ramp, _, brake = np.maximum(1, np.rint(steps * weights / weights.sum()).astype(int))
        return cls(ramp=int(ramp), hold=max(1, steps - int(ramp) - int(brake)), brake=int(brake))


def brake_time(v: float | F64, w: float | F64, limits: Limits) -> F64:
    """Time to stop from (v, w) with both decelerating together at the limits."""
    out: F64 = np.maximum(np.abs(v) / limits.a_max, np.abs(w) / limits.alpha_max)
    return out


def clamp_velocity(v: float, w: float, limits: Limits) -> tuple[float, float]:
    """(v, w) inside the velocity limits."""
    return (
        float(np.clip(v, limits.v_min, limits.v_max)),
        float(np.clip(w, -limits.w_max, limits.w_max)),
    )


def dynamic_window(
    v0: float, w0: float, limits: Limits, *, period_s: float, n_v: int, n_w: int
) -> tuple[F64, F64, F64]:
    """Candidate (v1, w1) and hold flags: an n_v x n_w grid over the velocities reachable in
    one period (zero snapped in where it is reachable), then the stop candidate (last)."""
    v_lo = max(limits.v_min, v0 - limits.a_max * period_s)
    v_hi = min(limits.v_max, v0 + limits.a_max * period_s)
    w_lo = max(-limits.w_max, w0 - limits.alpha_max * period_s)
    w_hi = min(limits.w_max, w0 + limits.alpha_max * period_s)
    vs, ws = _axis(v_lo, v_hi, n_v), _axis(w_lo, w_hi, n_w)
    vv, ww = np.meshgrid(vs, ws, indexing="ij")
    # the stop candidate brakes along the current arc; a velocity so small that its braking
    # time underflows to 0 (a subnormal w0) is already stopped
    braking_s = float(brake_time(v0, w0, limits))
    scale = max(0.0, 1.0 - period_s / braking_s) if braking_s > 0.0 else 0.0
    v1 = np.append(vv.ravel(), v0 * scale)
    w1 = np.append(ww.ravel(), w0 * scale)
    hold = np.ones_like(v1)
    hold[-1] = 0.0
    return v1, w1, hold


def _axis(lo: float, hi: float, n: int) -> F64:
    if n == 1 or hi - lo < 1e-12:
        return np.array([0.5 * (lo + hi)])
    out: F64 = np.linspace(lo, hi, n)
    if lo <= 0.0 <= hi:
        out[int(np.argmin(np.abs(out)))] = 0.0
    return out


@dataclass(frozen=True)
class Sweep:
    """Trajectories of N candidates over K sub-steps: poses (N, K+1, 3) as (x, y, yaw), and
    each sub-step's constant velocity (N, K) and duration (N, K)."""

    poses: F64
    v: F64
    w: F64
    dt: F64
    ramp: int
    """Sub-steps of the first control period: `poses[:, ramp]` is where each candidate is
    when the next command takes over."""


def sweep(
    pose: Pose2D,
    v0: float,
    w0: float,
    *,
    v1: F64,
    w1: F64,
    hold: F64,
    limits: Limits,
    period_s: float,
    horizon_s: float,
    sub: Substeps,
) -> Sweep:
    """The three-phase trajectories of candidates (v1, w1); `hold` scales phase 2 (0 or 1)."""
    n = v1.shape[0]
    f_ramp = (np.arange(sub.ramp) + 0.5) / sub.ramp
    # braking sub-steps of equal distance, not equal time, so the first (fastest) one is not
    # the one that sets the margin: boundaries at 1 - sqrt(1 - k/K) of the braking time
    edges = 1.0 - np.sqrt(1.0 - np.arange(sub.brake + 1) / sub.brake)
    f_brake = 1.0 - 0.5 * (edges[:-1] + edges[1:])  # velocity fraction at each mid-time

    def profile(x0: float, x1: F64) -> F64:
        """(N, K) values over the three phases: ramp from x0 to x1, hold x1, brake to 0."""
        out: F64 = np.concatenate(
            [
                x0 + np.outer(x1 - x0, f_ramp),
                np.repeat(x1[:, None], sub.hold, 1),
                np.outer(x1, f_brake),
            ],
            axis=1,
        )
        return out

    v, w = profile(v0, v1), profile(w0, w1)
    t_brake = brake_time(v1, w1, limits)
    dt = np.concatenate(
        [
            np.full((n, sub.ramp), period_s / sub.ramp),
            np.repeat((hold * horizon_s / sub.hold)[:, None], sub.hold, 1),
            np.outer(t_brake, np.diff(edges)),
        ],
        axis=1,
    )
    return Sweep(poses=integrate(pose, v, w, dt), v=v, w=w, dt=dt, ramp=sub.ramp)
