"""`nerfoot experiment reach`, closed-loop half: both controllers drive the robot to the
same goals near walls and furniture through the full daemon path, judged by the true robot.

The goals (`nerfoot.site.goals`, drawn with the seed in the camera's view) are one goal
about 5 cm from a wall (the paper's Fig. 1; 4.5 to 5.5 cm, the robot's collision shapes to
the wall) and `goals` more within 15 cm of a wall or furniture. Each controller gets a
fresh site (`nerfoot.site.loop.SiteLoop`: sim camera, the bundle's int8 model in
onnxruntime, fit, tracker, planner, zenoh on 127.0.0.1, receiver, physics) and drives
every route in turn: carried to the start, the goal sent, judged when the daemon reports it
reached (and the truth agrees), when it makes no progress for `stuck_s`, or after
`timeout_s`. `collisions` counts contact episodes of the URDF collision shapes with walls
and furniture at any physics step; `min_clearance_m` is the smallest clearance of any step.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from nerfoot.geometry import Pose2D
from nerfoot.sim.config import load_world_config
from nerfoot.sim.world import SimWorld
from nerfoot.site.goals import GoalRules, near_wall_routes
from nerfoot.site.loop import Route, RouteResult, SiteLoop

log = logging.getLogger(__name__)

WALL_GOAL = GoalRules(near_m=0.055, min_m=0.045, walls_only=True)
"""The Fig. 1 goal: the robot's collision shapes 5 cm (+-5 mm) from a wall."""


class LoopSettings(BaseModel):
    """How many goals, and how long each drive may take."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    goals: int = Field(default=20, ge=0, description="near-obstacle goals besides Fig. 1's")
    timeout_s: float = Field(default=60.0, gt=0, description="longest drive, s")
    stuck_s: float = Field(default=10.0, gt=0, description="no progress this long = stuck, s")
    http_port: int | None = Field(
        default=None,
        ge=0,
        le=65535,
        description="serve the daemon's live view, /status and /metrics on 127.0.0.1 while driving",
    )
    crops: bool = Field(
        default=False,
        description="the daemon segments tracked robots with the bundle's crop model "
        "(the gateway's `crops.enabled`)",
    )


@dataclass(frozen=True)
class ClosedLoopResult:
    """Every controller's drives, and their summary."""

    routes: tuple[Route, ...]
    drives: Mapping[str, tuple[RouteResult, ...]]
    summary: dict[str, Any]


def draw_routes(
    world_path: Path | None,
    seed: int,
    camera: str,
    robot: str,
    goals: int,
    *,
    margin_m: float,
    start_ok: Callable[[Pose2D], bool] | None = None,
    goal_ok: Callable[[Pose2D], bool] | None = None,
    wall_ok: Callable[[Pose2D], bool] | None = None,
) -> tuple[Route | None, tuple[Route, ...]]:
    """The Fig. 1 route (None where the view has no such wall) and `goals` near-obstacle
    routes no closer than `margin_m` admits a perfect footprint, in `camera`'s view, each
    starting where `start_ok` holds and ending where `goal_ok` does (the Fig. 1 goal where
    `wall_ok` does). The Fig. 1 goal is drawn whatever the margin: its 5 cm are the
    collision shapes', and the planner keeps its margin from the footprint, so a perfect
    footprint (`goal_ok`) is never admitted there under a margin of 4 cm or more;
    `wall_ok` says where the controller's own footprint is."""
    rules = GoalRules().for_margin(margin_m)
    with SimWorld(load_world_config(world_path), seed=seed) as world:
        wall = near_wall_routes(
            world, camera, robot, 1, seed, rules=WALL_GOAL, start_ok=start_ok, goal_ok=wall_ok
        )
        rest = near_wall_routes(
            world, camera, robot, goals, seed, rules=rules, start_ok=start_ok, goal_ok=goal_ok
        )
    return (wall[0] if wall else None), tuple(rest)


def _controller_summary(drives: tuple[RouteResult, ...]) -> dict[str, Any]:
    clearances = [d.min_clearance_m for d in drives if math.isfinite(d.min_clearance_m)]
    return {
        "goals": len(drives),
        "goals_reached": sum(d.reached for d in drives),
        "collisions": sum(d.collisions for d in drives),
        "min_clearance_m": min(clearances) if clearances else None,
        "outcomes": {o: sum(d.outcome == o for d in drives) for o in {d.outcome for d in drives}},
        "drives": [d.to_json() for d in drives],
    }


def run_closed_loop(
    bundle_dir: Path,
    robot: str,
    *,
    camera: str,
    calibration: str,
    controllers: tuple[str, ...],
    world_path: Path | None = None,
    seed: int = 0,
    margin_m: float,
    settings: LoopSettings | None = None,
    on_live: Callable[[str, str], None] | None = None,
    start_ok: Callable[[Pose2D], bool] | None = None,
    goal_ok: Callable[[Pose2D], bool] | None = None,
    wall_ok: Callable[[Pose2D], bool] | None = None,
) -> ClosedLoopResult:
    """Drive the same routes with each controller on the bundle, in world camera `camera`
    (the bundle's `calibration`). `on_live(controller, url)` is called as each controller
    starts driving, with its live view's address when `settings.http_port` is set. Routes
    start where `start_ok` holds (every controller admits the robot there at rest) and end
    where `goal_ok` does (a perfect footprint is admitted there at rest); the Fig. 1 goal
    where `wall_ok` does (the bundle's footprint is admitted there at rest)."""
    settings = settings or LoopSettings()
    wall, rest = draw_routes(
        world_path,
        seed,
        camera,
        robot,
        settings.goals,
        margin_m=margin_m,
        start_ok=start_ok,
        goal_ok=goal_ok,
        wall_ok=wall_ok,
    )
    routes = ((wall,) if wall else ()) + rest
    drives: dict[str, tuple[RouteResult, ...]] = {}
    for controller in controllers:
        loop = SiteLoop(
            bundle_dir,
            robot,
            cameras=(camera,),
            controller=controller,
            world=world_path,
            seed=seed,
            margin_m=margin_m,
            calibrations={camera: calibration},
            http_port=settings.http_port,
            crops=settings.crops,
        )
        done: list[RouteResult] = []
        if not routes:
            drives[controller] = ()
            continue
        with loop.running(routes[0].start):
            if on_live is not None:
                on_live(controller, loop.live_url or "")
            for i, route in enumerate(routes):
                result = loop.drive(route, timeout_s=settings.timeout_s, stuck_s=settings.stuck_s)
                log.info(
                    "%s goal %d/%d: %s in %.1f s, clearance %.3f m, %d collisions",
                    controller,
                    i + 1,
                    len(routes),
                    result.outcome,
                    result.seconds,
                    result.min_clearance_m,
                    result.collisions,
                )
                done.append(result)
        drives[controller] = tuple(done)
    summary = {
        "goals": len(routes),
        "near_m": GoalRules().near_m,
        "min_m": GoalRules().for_margin(margin_m).min_m,
        "controllers": {c: _controller_summary(d) for c, d in drives.items()},
        "wall_5cm": None if wall is None else _wall_goal(wall, drives),
        "timeout_s": settings.timeout_s,
        "stuck_s": settings.stuck_s,
        "crops": settings.crops,
    }
    return ClosedLoopResult(routes, drives, summary)


def _wall_goal(wall: Route, drives: Mapping[str, tuple[RouteResult, ...]]) -> dict[str, Any]:
    """Each controller's Fig. 1 drive (the first of its drives)."""
    g = wall.goal
    return {
        "goal": [g.x, g.y, g.yaw],
        **{
            c: {
                "outcome": d[0].outcome,
                "collisions": d[0].collisions,
                "min_clearance_m": d[0].min_clearance_m,
            }
            for c, d in drives.items()
        },
    }
