"""Routes to goals near walls and furniture, drawn with a seed, for the closed loop.

A goal is a floor pose (camera floor frame) where the true robot (its URDF collision
shapes) stands within `near_m` of a wall or a piece of furniture, and no closer than
`min_m`, with its true footprint on the camera's drivable floor: a pose a perfect
footprint can reach, where the image box of a tall robot overlaps the obstacle. Its route
starts `back_off_m` behind it, facing it, on clear floor; every pose on the straight way
in is clear too, so the drive tests the controller's safety check near the obstacle, not
path finding. A caller may also require the start to pass its own check (`start_ok`: where
every controller compared admits the robot at rest, so each can set off), and the goal too
(`goal_ok`: where a perfect footprint is admitted at rest with the camera's pose error,
which far from a camera keeps a robot decimetres from a wall). Candidates are
the 5 cm x 16 headings grid of `experiment reach`, visited in the seed's order; goals are
kept `spacing_m` apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from nerfoot.geometry import Footprint, Pose2D
from nerfoot.sim.contact import RoomContact, collision_footprint
from nerfoot.sim.robots import RobotModel, robot_model
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.grid import pose_grid
from nerfoot.site.loop import Route

NEAR_M = 0.15
"""Issue 31's near-wall goals: within 15 cm of a wall or furniture."""
CELL_M = 0.05
HEADINGS = 16
_PATH_STEP_M = 0.05


class GoalRules(BaseModel):
    """Which poses make goals, and how their routes start."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    near_m: float = Field(default=NEAR_M, gt=0, description="farthest a goal's obstacle, m")
    min_m: float = Field(
        default=0.03,
        ge=0,
        description="closest a goal may be, m: the planner's margin (2 cm by default) plus its "
        "boundary sampling (`for_margin`), so a perfect footprint is admitted there",
    )
    walls_only: bool = Field(
        default=False,
        description="the obstacle within `near_m` must be a wall (the paper's Fig. 1 case)",
    )
    back_off_m: tuple[float, ...] = Field(
        default=(2.4, 2.0, 1.6, 1.2, 0.9, 0.7, 0.5),
        min_length=1,
        description="start distances behind the goal, m, tried in order (far first: a tall "
        "robot's image box overlaps walls from far away, and its start must be where the "
        "box controller admits it)",
    )
    start_clear_m: float = Field(
        default=0.10,
        ge=0,
        description="the start's own clearance, m: carried there, the robot must not start "
        "at the wall",
    )
    spacing_m: float = Field(default=0.25, ge=0, description="least distance between goals, m")

    def for_margin(self, margin_m: float) -> GoalRules:
        """These rules with `min_m` where a perfect footprint is admitted under the planner's
        `margin_m` (1 cm beyond it: its boundary samples need half their spacing more)."""
        return self.model_copy(update={"min_m": margin_m + SAMPLING_M})


SAMPLING_M = 0.01
"""What the planner's boundary sampling adds to its margin near an obstacle, rounded up."""


def _grid(region: BaseGeometry, rng: np.random.Generator) -> Iterator[Pose2D]:
    """The reach grid's poses inside `region`, in a seeded order."""
    poses = pose_grid(region, CELL_M, HEADINGS).poses
    for i in rng.permutation(len(poses)):
        yield Pose2D(*map(float, poses[i]))


class RoutePlanner:
    """Draws near-obstacle routes in one camera's view of a world, for one robot."""

    def __init__(self, world: SimWorld, camera: str, robot: str | RobotModel) -> None:
        self.world = world
        self.camera = camera
        self.model = robot if isinstance(robot, RobotModel) else robot_model(robot)
        self.footprint: Footprint = collision_footprint(self.model)
        self.region = shapely.union_all(world.drivable_floor(camera))
        self._T = world.T_world_floor(camera)

    def _on_floor(self, pose: Pose2D) -> bool:
        return bool(self.region.contains(Polygon(self.footprint.at(pose))))

    def _clearance(self, contact: RoomContact, pose: Pose2D, walls: bool) -> float:
        world_pose = transform_pose(self._T, pose)
        return contact.wall_clearance(world_pose) if walls else contact.clearance(world_pose)

    def _start(
        self,
        contact: RoomContact,
        goal: Pose2D,
        rules: GoalRules,
        start_ok: Callable[[Pose2D], bool] | None,
    ) -> Pose2D | None:
        c, s = math.cos(goal.yaw), math.sin(goal.yaw)
        for back in rules.back_off_m:
            start = Pose2D(goal.x - back * c, goal.y - back * s, goal.yaw)
            way = [
                Pose2D(goal.x - d * c, goal.y - d * s, goal.yaw)
                for d in np.arange(0.0, back + 1e-9, _PATH_STEP_M)
            ]
            if (
                all(self._on_floor(q) for q in way)
                and self._clearance(contact, start, False) >= rules.start_clear_m
                and all(self._clearance(contact, q, False) >= rules.min_m for q in way)
                and (start_ok is None or start_ok(start))
            ):
                return start
        return None

    def routes(
        self,
        count: int,
        seed: int,
        rules: GoalRules | None = None,
        start_ok: Callable[[Pose2D], bool] | None = None,
        goal_ok: Callable[[Pose2D], bool] | None = None,
    ) -> list[Route]:
        """Up to `count` routes (fewer only where the view holds no more)."""
        rules = rules or GoalRules()
        rng = np.random.default_rng(seed)
        out: list[Route] = []
        with RoomContact(self.world.config, self.model) as contact:
            for goal in _grid(self.region, rng):
                if len(out) >= count:
                    break
                if any(
                    math.hypot(goal.x - r.goal.x, goal.y - r.goal.y) < rules.spacing_m for r in out
                ):
                    continue
                if not self._on_floor(goal):
                    continue
                near = self._clearance(contact, goal, rules.walls_only)
                if not rules.min_m <= near <= rules.near_m:
                    continue
                if self._clearance(contact, goal, False) < rules.min_m:
                    continue
                if goal_ok is not None and not goal_ok(goal):
                    continue
                start = self._start(contact, goal, rules, start_ok)
                if start is not None:
                    out.append(Route(self.camera, start, goal))
        return out


def near_wall_routes(
    world: SimWorld,
    camera: str,
    robot: str | RobotModel,
    count: int,
    seed: int,
    *,
    rules: GoalRules | None = None,
    start_ok: Callable[[Pose2D], bool] | None = None,
    goal_ok: Callable[[Pose2D], bool] | None = None,
) -> list[Route]:
    """`count` seeded routes to goals near walls and furniture in `camera`'s view."""
    return RoutePlanner(world, camera, robot).routes(count, seed, rules, start_ok, goal_ok)
