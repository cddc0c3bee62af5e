"""The true robot against the room: contact, clearance and floor projection of its URDF
collision shapes.

`SimWorld` builds its room for the renderer, visual shapes only. `RoomContact` builds the
same room as collision geometry in a pybullet client of its own, with the robot loaded from
its URDF (collision shapes as the URDF gives them): each wall a slab of `WALL_THICKNESS_M`
outside the room's outline, up to the wall height (the slabs are the triangles of the ring
between the outline and its offset, so a non-convex room is walled exactly), and every
piece of furniture the boxes the renderer draws (`nerfoot.sim.world.furniture_boxes`).
Distances are pybullet's `getClosestPoints` between the robot body and each obstacle body.

`collision_footprint` is the robot's *true footprint* for the planner's rule: the floor
projection of its collision shapes (vertical rays cast down through a 2 mm grid, the hits
outlined as `nerfoot.sim.robots` outlines the visual silhouette). The visual footprint
(`RobotModel.footprint`, what a trained bundle learns from images) can differ from it: the
Husky's collision box is 1 cm longer than its bumpers.
"""

from __future__ import annotations

import logging
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon

from drivers.closing import Closing
from nerfoot.errors import InputError
from nerfoot.geometry import Footprint, Pose2D, image_to_floor
from nerfoot.sim.bullet import p
from nerfoot.sim.config import WorldConfig
from nerfoot.sim.robots import (
    RobotModel,
    load_body,
    place_body,
    robot_model,
    silhouette_outline,
    top_camera,
)
from nerfoot.sim.world import furniture_boxes

log = logging.getLogger(__name__)

WALL_THICKNESS_M = 0.3
"""Thickness of each wall slab: thicker than any robot's step between two checks, so no
pose puts a robot through a wall without touching it."""
TOUCH_M = 1e-3
"""Closer than this counts as contact: pybullet's closest-point distances between the
primitives and convex hulls used here are exact to well under a millimetre, and a robot
1 mm from a wall is touching it for any purpose a planner has."""
_RAY_PIXEL_M = 0.002
_RAY_BATCH = 8_192  # under pybullet's most rays per rayTestBatch call (16383)
_RAY_MARGIN_M = 0.05


class RoomContact(Closing):
    """One robot's collision shapes against one room's walls and furniture (a context
    manager; poses in the world frame). InputError for a robot without collision shapes."""

    def __init__(self, config: WorldConfig, robot: str | RobotModel) -> None:
        self.model = robot if isinstance(robot, RobotModel) else robot_model(robot)
        collision_footprint(self.model)  # a robot without collision shapes would touch nothing
        self._client = int(p.connect(p.DIRECT))
        try:
            self._obstacles = [self._walls(config), *self._furniture(config)]
            self._body = load_body(self._client, self.model.urdf)
        except BaseException:
            self.close()
            raise

    def _walls(self, config: WorldConfig) -> int:
        room = Polygon(config.room.corners_m)
        ring = room.buffer(WALL_THICKNESS_M, join_style="mitre").difference(room)
        h = config.room.wall_height_m
        shapes = []
        for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(ring)):
            xy = np.asarray(tri.exterior.coords)[:3]
            prism = [[x, y, z] for z in (0.0, h) for x, y in xy]
            shapes.append(
                p.createCollisionShape(p.GEOM_MESH, vertices=prism, physicsClientId=self._client)
            )
        return self._compound(shapes, [(0.0, 0.0, 0.0)] * len(shapes), (0.0, 0.0, 0.0), 0.0)

    def _furniture(self, config: WorldConfig) -> list[int]:
        bodies = []
        for item in config.furniture:
            boxes = furniture_boxes(item)
            shapes = [
                p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=list(half), physicsClientId=self._client
                )
                for _, half in boxes
            ]
            centres = [c for c, _ in boxes]
            position = (item.position_m[0], item.position_m[1], 0.0)
            bodies.append(self._compound(shapes, centres, position, math.radians(item.yaw_deg)))
        return bodies

    def _compound(
        self,
        shapes: list[int],
        centres: list[tuple[float, float, float]],
        position: tuple[float, float, float],
        yaw: float,
    ) -> int:
        """One static body of `shapes` (fixed links), each at its centre in the body's frame,
        the body at `position` turned by `yaw`: one closest-point query covers them all."""
        n = len(shapes)
        return int(
            p.createMultiBody(
                baseMass=0,
                baseCollisionShapeIndex=-1,
                basePosition=position,
                baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, yaw)),
                linkMasses=[0.0] * n,
                linkCollisionShapeIndices=shapes,
                linkVisualShapeIndices=[-1] * n,
                linkPositions=centres,
                linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
                linkInertialFramePositions=[(0.0, 0.0, 0.0)] * n,
                linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
                linkParentIndices=[0] * n,
                linkJointTypes=[p.JOINT_FIXED] * n,
                linkJointAxis=[(0.0, 0.0, 1.0)] * n,
                physicsClientId=self._client,
            )
        )

    def clearance(self, pose: Pose2D, within_m: float = 1.0) -> float:
        """Smallest distance (metres) from the robot at `pose` to any wall or furniture;
        `inf` when nothing is within `within_m`; <= 0 on contact."""
        place_body(self._client, self._body, self.model, pose)
        best = math.inf
        for obstacle in self._obstacles:
            points = p.getClosestPoints(
                self._body, obstacle, within_m, physicsClientId=self._client
            )
            for point in points:
                best = min(best, float(point[8]))
        return best

    def wall_clearance(self, pose: Pose2D, within_m: float = 1.0) -> float:
        """Like `clearance`, to the walls alone (furniture ignored)."""
        place_body(self._client, self._body, self.model, pose)
        points = p.getClosestPoints(
            self._body, self._obstacles[0], within_m, physicsClientId=self._client
        )
        return min((float(point[8]) for point in points), default=math.inf)

    def touches(self, pose: Pose2D) -> bool:
        """Whether the robot at `pose` touches a wall or furniture (within `TOUCH_M`)."""
        return self.clearance(pose, TOUCH_M) <= TOUCH_M

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self._client >= 0:
            p.disconnect(self._client)
        self._client = -1


def collision_overhang_m(robot: str | RobotModel) -> float:
    """How far (metres) the URDF's collision shapes reach past the robot's visible outline
    (its visual footprint), 0 where they lie within it: what a footprint learned from images
    cannot know, and a planner judged by the collision shapes must keep as extra margin.
    The Husky's collision box reaches 5 cm past its bumpers' rounded corners."""
    model = robot if isinstance(robot, RobotModel) else robot_model(robot)
    visual = model.footprint.shapely()
    outline = shapely.segmentize(collision_footprint(model).shapely().exterior, 0.005)
    points = shapely.points(np.asarray(outline.coords))
    return float(np.max(shapely.distance(visual, points)))


def collision_footprint(robot: str | RobotModel) -> Footprint:
    """The floor projection of the robot's URDF collision shapes, outlined (SPEC robot
    frame, slots narrower than `nerfoot.sim.robots.GAP_M` closed); measured once per URDF."""
    model = robot if isinstance(robot, RobotModel) else robot_model(robot)
    return _projected(model.urdf, model.urdf.stat().st_mtime, model.ground_offset_m)


@lru_cache(maxsize=8)
def _projected(urdf: Path, mtime: float, ground_offset_m: float) -> Footprint:
    del mtime  # part of the cache key: a changed URDF is measured again
    client = int(p.connect(p.DIRECT))
    try:
        body = load_body(client, urdf, (0.0, 0.0, ground_offset_m))
        # ray tests read the broadphase boxes, which stay where loadURDF left them (offset
        # by the links' inertial frames) until collision detection runs once
        p.performCollisionDetection(physicsClientId=client)
        lo, hi = _aabb(client, body)
        span = float(max(hi[0] - lo[0], hi[1] - lo[1])) + 2.0 * _RAY_MARGIN_M
        size = math.ceil(span / _RAY_PIXEL_M)
        centre = (float(lo[0] + hi[0]) / 2.0, float(lo[1] + hi[1]) / 2.0)
        camera, T = top_camera(centre, _RAY_PIXEL_M, size, 1.0)
        vv, uu = np.mgrid[0:size, 0:size]
        uv = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
        xy = image_to_floor(camera, T, uv)
        top, bottom = float(hi[2]) + _RAY_MARGIN_M, float(lo[2]) - _RAY_MARGIN_M
        hit = np.zeros(len(xy), dtype=bool)
        for start in range(0, len(xy), _RAY_BATCH):
            chunk = xy[start : start + _RAY_BATCH]
            froms = np.column_stack([chunk, np.full(len(chunk), top)]).tolist()
            tos = np.column_stack([chunk, np.full(len(chunk), bottom)]).tolist()
            results = p.rayTestBatch(froms, tos, physicsClientId=client)
            hit[start : start + len(chunk)] = [r[0] == body for r in results]
    finally:
        p.disconnect(client)
    if not hit.any():
        raise InputError("the robot has no collision shapes to judge contact by", path=urdf)
    return silhouette_outline(hit.reshape(size, size), camera, T, _RAY_PIXEL_M)


def _aabb(client: int, body: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    boxes = [
        p.getAABB(body, link, physicsClientId=client)
        for link in range(-1, p.getNumJoints(body, physicsClientId=client))
    ]
    lo = np.min([b[0] for b in boxes], axis=0).astype(np.float64)
    hi = np.max([b[1] for b in boxes], axis=0).astype(np.float64)
    return lo, hi
