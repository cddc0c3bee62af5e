"""Differential-drive motion shared by the planner and the simulator: the limits a robot's
motion keeps, and exact arc integration of piecewise-constant velocities."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.polygon import Pose2D

F64 = npt.NDArray[np.float64]


class VelocityLimits(Protocol):
    """A robot's velocity and acceleration limits, as the planner and the simulator read them
    (the edge config's `LimitsConfig` fits)."""

    @property
    def v_max(self) -> float: ...
    @property
    def w_max(self) -> float: ...
    @property
    def a_max(self) -> float: ...
    @property
    def alpha_max(self) -> float: ...


def integrate(pose: Pose2D, v: F64, w: F64, dt: F64) -> F64:
    """Poses (N, K+1, 3) after piecewise-constant (v, w) over durations dt (N, K): exact arcs."""
    n, k = v.shape
    dyaw = w * dt
    yaw = np.empty((n, k + 1))
    yaw[:, 0] = pose.yaw
    np.cumsum(dyaw, axis=1, out=yaw[:, 1:])
    yaw[:, 1:] += pose.yaw
    mid = yaw[:, :-1] + 0.5 * dyaw
    chord = v * dt * np.sinc(dyaw / (2.0 * np.pi))  # exact chord length of the arc
    out = np.empty((n, k + 1, 3))
    out[:, 0, 0], out[:, 0, 1] = pose.x, pose.y
    np.cumsum(chord * np.cos(mid), axis=1, out=out[:, 1:, 0])
    np.cumsum(chord * np.sin(mid), axis=1, out=out[:, 1:, 1])
    out[:, 1:, 0] += pose.x
    out[:, 1:, 1] += pose.y
    out[:, :, 2] = yaw
    return out
