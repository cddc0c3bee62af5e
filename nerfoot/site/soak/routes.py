"""Patrol routes near walls and furniture in a camera's view, until
`nerfoot.site.goals.near_wall_routes` lands.

The robot may stand anywhere its circumscribed circle (radius `r` about its origin) stays
`gap_m` clear of the room's walls and furniture and inside the camera's drivable floor:
that floor eroded by `r + gap_m`. Points on that region's edge that are within a few
centimetres of `r + gap_m` from an obstacle (not merely from the edge of the view) stand
next to a wall or a piece of furniture, at any heading. The patrol goes back and forth
between the two such points farthest apart (at most `leg_m`), turning at each end; where
the camera sees fewer than two, between the ends of the region's long axis.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from nerfoot.geometry import Pose2D, invert
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.loop import Route

_STEP_M = 0.05
"""How finely the region's edge is sampled for patrol ends."""
_NEAR_M = 0.03
"""An edge point this much farther than `r + gap_m` from every obstacle is bounded by the
view, not by a wall."""


def patrol_routes(
    world: SimWorld, camera: str, robot: str, gap_m: float, leg_m: float
) -> list[Route]:
    """The two legs of a patrol (there and back) in `camera`'s floor frame; ValueError
    where the camera sees no floor wide enough for the robot."""
    radius = float(np.max(np.hypot(*np.asarray(world.robot_footprint(robot).points).T)))
    inset = radius + gap_m
    floor = max(world.drivable_floor(camera, frame="world"), key=lambda p: p.area)
    region = floor.buffer(-inset)
    if isinstance(region, Polygon) is False:
        region = max(getattr(region, "geoms", []), key=lambda p: p.area, default=Polygon())
    if region.is_empty:
        raise ValueError(f"camera {camera} sees no floor {inset:.2f} m inside its edges")
    walls = world.free_space().boundary
    edge = region.exterior
    samples = [edge.interpolate(d) for d in np.arange(0.0, edge.length, _STEP_M)]
    near = [p for p in samples if walls.distance(p) <= inset + _NEAR_M]
    pairs = [
        (a, b)
        for a, b in itertools.combinations(near, 2)
        if a.distance(b) <= leg_m and region.buffer(1e-6).contains(LineString([a, b]))
    ]
    if pairs:
        a, b = max(pairs, key=lambda ab: ab[0].distance(ab[1]))
    else:
        a, b = _long_axis(region, leg_m)
    T = invert(world.T_world_floor(camera))
    yaw = math.atan2(b.y - a.y, b.x - a.x)
    there = transform_pose(T, Pose2D(b.x, b.y, yaw))
    back = transform_pose(T, Pose2D(a.x, a.y, yaw + math.pi))
    start = transform_pose(T, Pose2D(a.x, a.y, yaw))
    return [
        Route(camera, start, there),
        Route(camera, transform_pose(T, Pose2D(b.x, b.y, yaw + math.pi)), back),
    ]


def _long_axis(region: Polygon, leg_m: float) -> tuple[Point, Point]:
    """The ends of the region's long axis through its representative point, at most
    `leg_m` apart."""
    corners = list(region.minimum_rotated_rectangle.exterior.coords)[:4]
    (ax, ay), (bx, by) = max(
        ((corners[i], corners[i + 1]) for i in range(2)), key=lambda e: math.dist(*e)
    )
    length = math.dist((ax, ay), (bx, by))
    ux, uy = (bx - ax) / length, (by - ay) / length
    c = region.representative_point()
    ends = []
    for sign in (-1.0, 1.0):
        reach = 0.0
        while reach < leg_m / 2 and region.contains(
            Point(c.x + sign * (reach + _STEP_M) * ux, c.y + sign * (reach + _STEP_M) * uy)
        ):
            reach += _STEP_M
        ends.append(Point(c.x + sign * reach * ux, c.y + sign * reach * uy))
    return ends[0], ends[1]
