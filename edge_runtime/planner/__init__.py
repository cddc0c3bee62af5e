"""Trajectory planner: candidate arcs whose swept footprint must stay on the drivable floor.

    floor = DrivableFloor.from_polygons(polys_xy, resolution=0.01)
    planner = Planner(footprint, PlannerParams(), camera=cam, T_cam_floor=T, robot_height=0.4)
    res = planner.plan(pose, (v, w), goal, floor, limits)
    res.command  # (v, w) or None = stop

`PlannerParams(footprint="box")` checks the robot's image bounding box instead (the paper's
baseline), so the two can be compared. docs/planner.md describes the check and its figures.
"""

from edge_runtime.planner.floor import DrivableFloor
from edge_runtime.planner.goals import Goal, GoalFollower
from edge_runtime.planner.kinematics import Sweep
from edge_runtime.planner.params import Limits, PlannerParams
from edge_runtime.planner.planner import Planner, PlanResult
from nerfoot.geometry.motion import VelocityLimits

__all__ = [
    "DrivableFloor",
    "Goal",
    "GoalFollower",
    "Limits",
    "PlanResult",
    "Planner",
    "PlannerParams",
    "Sweep",
    "VelocityLimits",
]
