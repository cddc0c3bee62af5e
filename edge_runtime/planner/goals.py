"""Goals: a floor pose or a waypoint list in one camera's floor frame, and their parsing.

A goal arrives from the config file or as JSON on zenoh `nerfoot/<robot>/goal`:
`{"camera": "cam0", "pose": [x, y, yaw]}` or
`{"camera": "cam0", "waypoints": [[x, y], ...], "yaw": 1.57, "tolerance_m": 0.1}`; with
`"frame": "site"` and no camera, the coordinates are the site frame's (docs/site.md), and
the gateway carries the goal into each camera's floor frame (`Goal.carried`).
Bad input, NaN and infinity included, is an `InputError` naming the field, never another
exception: a goal comes from the network.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D

Point = tuple[float, float]
MAX_WAYPOINTS = 256
"""Waypoints one goal may hold: a route across a floor has a handful, and the planner and
/status handle each goal's list on the event loop."""


@dataclass(frozen=True)
class Goal:
    """Waypoints (metres, floor frame of `camera`) to pass in order; the last may carry a yaw."""

    waypoints: tuple[Point, ...]
    yaw: float | None = None
    tolerance_m: float = 0.15
    yaw_tolerance_rad: float = 0.2
    camera: str | None = None
    frame: Literal["camera", "site"] = "camera"
    """`site`: the coordinates are the site frame's (and `camera` is None)"""

    def __post_init__(self) -> None:
        if not 1 <= len(self.waypoints) <= MAX_WAYPOINTS:
            raise ValueError(f"a goal needs 1 to {MAX_WAYPOINTS} waypoints")
        flat = [c for p in self.waypoints for c in p]
        if not all(math.isfinite(c) for c in flat) or any(len(p) != 2 for p in self.waypoints):
            raise ValueError("waypoints must be finite (x, y) pairs")
        if self.yaw is not None and not math.isfinite(self.yaw):
            raise ValueError("yaw must be finite")
        if self.tolerance_m <= 0.0 or self.yaw_tolerance_rad <= 0.0:
            raise ValueError("tolerances must be positive")

    def carried(self, T_floor_site: Pose2D, camera: str) -> Goal:
        """This site-frame goal in `camera`'s floor frame, `T_floor_site` taking site
        coordinates there (waypoints moved, the heading turned)."""
        moved = T_floor_site.apply(self.waypoints)
        yaw = None if self.yaw is None else wrap_angle(self.yaw + T_floor_site.yaw)
        return replace(
            self,
            waypoints=tuple((float(x), float(y)) for x, y in moved),
            yaw=yaw,
            camera=camera,
            frame="camera",
        )

    @classmethod
    def pose(cls, x: float, y: float, yaw: float | None = None, **kw: Any) -> Goal:
        """A single floor pose (heading optional)."""
        return cls(waypoints=((float(x), float(y)),), yaw=yaw, **kw)

    @classmethod
    def from_config(cls, cfg: Any) -> Goal:
        """From a config object with `waypoints`, `tolerance_m`, optional `camera`, `yaw`."""
        return cls(
            waypoints=tuple((float(x), float(y)) for x, y in cfg.waypoints),
            yaw=getattr(cfg, "yaw", None),
            tolerance_m=float(getattr(cfg, "tolerance_m", 0.15)),
            yaw_tolerance_rad=float(getattr(cfg, "yaw_tolerance_rad", 0.2)),
            camera=getattr(cfg, "camera", None),
        )

    @classmethod
    def from_json(cls, payload: bytes | str | dict[str, Any], source: str = "goal") -> Goal:
        """Parse a goal message; bad input raises `InputError` naming `source` and the field."""
        try:
            obj = json.loads(payload) if isinstance(payload, bytes | str) else payload
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise InputError(f"not valid JSON: {exc}", path=source) from None
        try:
            msg = _GoalMessage.model_validate(obj)
        except ValidationError as exc:
            raise InputError.from_validation(exc, path=source) from exc
        try:  # what the message model does not check, Goal does
            if msg.pose is not None:
                return cls.pose(
                    *msg.pose,
                    tolerance_m=msg.tolerance_m,
                    yaw_tolerance_rad=msg.yaw_tolerance_rad,
                    camera=msg.camera,
                    frame=msg.frame,
                )
            assert msg.waypoints is not None
            return cls(
                waypoints=tuple(msg.waypoints),
                yaw=msg.yaw,
                tolerance_m=msg.tolerance_m,
                yaw_tolerance_rad=msg.yaw_tolerance_rad,
                camera=msg.camera,
                frame=msg.frame,
            )
        except ValueError as exc:
            raise InputError(str(exc), path=source) from None

    def to_json(self) -> dict[str, Any]:
        """The message form (`from_json` reads it back)."""
        frame = {"frame": "site"} if self.frame == "site" else {}
        return {
            **frame,
            "camera": self.camera,
            "waypoints": [list(p) for p in self.waypoints],
            "yaw": self.yaw,
            "tolerance_m": self.tolerance_m,
            "yaw_tolerance_rad": self.yaw_tolerance_rad,
        }


class _GoalMessage(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    camera: str | None = Field(default=None, description="camera whose floor frame is used")
    frame: Literal["camera", "site"] = Field(
        default="camera",
        description="`site`: coordinates in the site frame, no camera (docs/site.md)",
    )
    pose: tuple[float, float, float | None] | None = Field(
        default=None, description="[x, y, yaw] (yaw may be null)"
    )
    waypoints: list[Point] | None = Field(
        default=None, min_length=1, max_length=MAX_WAYPOINTS, description="[[x, y], ...]"
    )
    yaw: float | None = Field(
        default=None, allow_inf_nan=False, description="heading at the last waypoint, radians"
    )
    tolerance_m: float = Field(default=0.15, gt=0, allow_inf_nan=False)
    yaw_tolerance_rad: float = Field(default=0.2, gt=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_kind(self) -> _GoalMessage:
        if (self.pose is None) == (self.waypoints is None):
            raise ValueError("give exactly one of `pose` or `waypoints`")
        if self.frame == "site" and self.camera is not None:
            raise ValueError("a site-frame goal names no camera")
        if self.pose is not None and self.yaw is not None:
            raise ValueError("`yaw` goes with `waypoints`; a `pose` carries its own")
        values = list(self.pose or ()) + [c for p in self.waypoints or () for c in p]
        if not all(math.isfinite(v) for v in values if v is not None):
            raise ValueError("coordinates must be finite")
        return self


class GoalFollower:
    """Which waypoint of a goal is current: a waypoint within tolerance is passed, in order."""

    def __init__(self, goal: Goal) -> None:
        self.goal = goal
        self.index = 0

    @property
    def target(self) -> Point:
        """The waypoint being driven to."""
        return self.goal.waypoints[self.index]

    @property
    def is_final(self) -> bool:
        """Whether the current waypoint is the last one."""
        return self.index == len(self.goal.waypoints) - 1

    def update(self, pose: Pose2D) -> bool:
        """Advance past reached waypoints; True when the whole goal is reached at `pose`."""
        while not self.is_final and _dist(pose, self.target) <= self.goal.tolerance_m:
            self.index += 1
        if not self.is_final or _dist(pose, self.target) > self.goal.tolerance_m:
            return False
        yaw = self.goal.yaw
        return yaw is None or abs(wrap_angle(pose.yaw - yaw)) <= self.goal.yaw_tolerance_rad


def wrap_angle(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _dist(pose: Pose2D, p: Point) -> float:
    return math.hypot(pose.x - p[0], pose.y - p[1])
