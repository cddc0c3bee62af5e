"""Patrol routes in a camera's view, until `nerfoot.site.goals.near_wall_routes` lands.

Two poses on the long axis of the camera's largest drivable floor piece, each `inset_m`
inside its edge (the robot's reach plus a margin), facing each other: the robot patrols
back and forth along the floor the camera sees best, turning at either end near the
piece's edge (walls and furniture bound it).
"""

from __future__ import annotations

import math

from shapely.geometry import Point, Polygon

from nerfoot.geometry import Pose2D
from nerfoot.sim.world import SimWorld
from nerfoot.site.loop import Route

_STEP_M = 0.05
"""How finely the legs' ends are searched along the axis."""


def patrol_routes(world: SimWorld, camera: str, inset_m: float, leg_m: float) -> list[Route]:
    """The two legs of a patrol (there and back, each at most `leg_m` long) in `camera`'s
    floor frame; ValueError where the camera sees no floor wide enough."""
    pieces = world.drivable_floor(camera)
    floor = max(pieces, key=lambda p: p.area).buffer(-inset_m)
    if floor.is_empty or not isinstance(floor, Polygon):
        raise ValueError(f"camera {camera} sees no floor {inset_m} m inside its edges")
    box = floor.minimum_rotated_rectangle
    corners = list(box.exterior.coords)[:4]
    edges = [(corners[i], corners[(i + 1) % 4]) for i in range(2)]
    (ax, ay), (bx, by) = max(edges, key=lambda e: math.dist(*e))
    c = floor.representative_point()
    ux, uy = (bx - ax) / math.dist((ax, ay), (bx, by)), (by - ay) / math.dist((ax, ay), (bx, by))
    ends = []
    for sign in (-1.0, 1.0):
        reach = 0.0
        while reach < leg_m / 2 and floor.contains(
            Point(c.x + sign * (reach + _STEP_M) * ux, c.y + sign * (reach + _STEP_M) * uy)
        ):
            reach += _STEP_M
        ends.append((c.x + sign * reach * ux, c.y + sign * reach * uy))
    (x0, y0), (x1, y1) = ends
    yaw = math.atan2(y1 - y0, x1 - x0)
    a, b = Pose2D(x0, y0, yaw), Pose2D(x1, y1, yaw + math.pi)
    return [Route(camera, a, Pose2D(x1, y1, yaw)), Route(camera, b, Pose2D(x0, y0, yaw + math.pi))]
