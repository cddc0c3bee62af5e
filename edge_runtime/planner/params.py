"""Planner parameters and the robot's velocity and acceleration limits."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

from nerfoot.geometry.motion import VelocityLimits

FootprintMode = Literal["footprint", "box"]


@dataclass(frozen=True)
class Limits:
    """Velocity (m/s, rad/s) and acceleration (m/s^2, rad/s^2) limits; `v_min < 0` reverses."""

    v_max: float
    w_max: float
    a_max: float = 1.0
    alpha_max: float = 3.0
    v_min: float = 0.0

    def __post_init__(self) -> None:
        if min(self.v_max, self.w_max, self.a_max, self.alpha_max) <= 0.0:
            raise ValueError("limits must be positive")
        if self.v_min > 0.0:
            raise ValueError("v_min must be <= 0")

    @classmethod
    def of(cls, limits: VelocityLimits) -> Limits:
        """Any object with `v_max`, `w_max`, `a_max`, `alpha_max` (and optionally `v_min`)."""
        if isinstance(limits, Limits):
            return limits
        return cls(
            v_max=float(limits.v_max),
            w_max=float(limits.w_max),
            a_max=float(limits.a_max),
            alpha_max=float(limits.alpha_max),
            v_min=float(getattr(limits, "v_min", 0.0)),
        )


@dataclass(frozen=True)
class PlannerParams:
    """How candidates are made, checked and scored (docs/planner.md explains each choice)."""

    footprint: FootprintMode = "footprint"
    """`footprint`: check the real footprint on the floor; `box`: the paper's baseline, the
    robot's axis-aligned image bounding box must stay inside the drivable region in the image."""
    horizon_s: float = 1.0
    """How long each candidate holds its velocity before the braking tail (seconds)."""
    period_s: float = 1.0 / 15.0
    """Control period: the time over which the robot ramps to a command (seconds)."""
    steps: int = 20
    """Sub-steps per candidate trajectory; each is checked with a margin of half the largest
    footprint-point motion within it, so the margin grows with speed (docs/planner.md)."""
    n_v: int = 16
    """Linear velocity samples across the dynamic window."""
    n_w: int = 16
    """Angular velocity samples across the dynamic window."""
    margin_m: float = 0.0
    """Extra clearance kept from forbidden floor, on top of the check's own sampling margins."""
    w_progress: float = 1.0
    """Weight of progress towards the goal."""
    w_heading: float = 0.3
    """Weight of facing the goal at the end of the candidate."""
    w_clearance: float = 0.2
    """Weight of clearance from forbidden floor (capped at `clearance_cap_m`)."""
    w_smooth: float = 0.05
    """Weight of staying near the current velocity."""
    clearance_cap_m: float = 0.3
    """Clearance beyond this does not score higher."""
    yaw_weight_m: float = 0.3
    """Metres of cost per radian of heading error at a goal that has a heading."""

    def __post_init__(self) -> None:
        if self.footprint not in ("footprint", "box"):
            raise ValueError(f"footprint must be 'footprint' or 'box', not {self.footprint!r}")
        if self.steps < 3 or self.n_v < 1 or self.n_w < 1:
            raise ValueError("steps >= 3, n_v >= 1 and n_w >= 1 are required")
        if min(self.horizon_s, self.period_s) <= 0.0 or self.margin_m < 0.0:
            raise ValueError("horizon_s, period_s must be > 0 and margin_m >= 0")

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> PlannerParams:
        """From a config section (e.g. the edge config's planner, options merged in)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown planner parameters: {', '.join(unknown)}")
        return cls(**values)
