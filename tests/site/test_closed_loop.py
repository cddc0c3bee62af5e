"""The closed loop at the simulated site: the gateway daemon on a bundle (the stand-in's
colour model in onnxruntime, int8), the world's camera as its `sim` source, its commands over
zenoh on 127.0.0.1 to the robot's `Receiver`, whose setpoints move the robot in `SimSite`,
where its URDF collision shapes are judged against the room at every physics step."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from shapely.geometry import Polygon

from edge_runtime.config import PlannerConfig
from nerfoot.sim.config import default_world_path
from nerfoot.sim.contact import RoomContact, collision_footprint
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.goals import NEAR_M, GoalRules, near_wall_routes
from nerfoot.site.reach import ReachSettings, run_reach, write_reach_report
from nerfoot.site.reach_loop import WALL_GOAL, LoopSettings
from nerfoot.site.standin import write_standin

COARSE = ReachSettings(cell_m=0.1, headings=8)


@pytest.fixture(scope="module")
def standin(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(slab URDF, its truth bundle)."""
    urdf, bundle = write_standin(tmp_path_factory.mktemp("standin"))
    return urdf, bundle.root


def test_routes_end_near_an_obstacle_on_clear_floor(standin: tuple[Path, Path]) -> None:
    urdf, _ = standin
    rules = GoalRules()
    with SimWorld.load(None) as world, RoomContact(world.config, str(urdf)) as contact:
        routes = near_wall_routes(world, "cam2", str(urdf), 6, seed=3)
        again = near_wall_routes(world, "cam2", str(urdf), 6, seed=3)
        walls = near_wall_routes(world, "cam2", str(urdf), 1, seed=3, rules=WALL_GOAL)
        T = world.T_world_floor("cam2")
        region = Polygon().union(*world.drivable_floor("cam2"))
        footprint = collision_footprint(str(urdf))
        for route in routes:
            near = contact.clearance(transform_pose(T, route.goal))
            assert rules.min_m <= near <= NEAR_M
            assert contact.clearance(transform_pose(T, route.start)) >= rules.start_clear_m
            assert region.contains(Polygon(footprint.at(route.goal)))
            back = math.hypot(route.goal.x - route.start.x, route.goal.y - route.start.y)
            assert min(abs(back - b) for b in rules.back_off_m) < 1e-9
            assert route.start.yaw == route.goal.yaw
        wall = contact.wall_clearance(transform_pose(T, walls[0].goal))
    assert len(routes) == 6 and routes == again  # the seed decides
    assert WALL_GOAL.min_m <= wall <= WALL_GOAL.near_m


WALL_CAMERA = """
[[cameras]]
name = "cam1"
position_m = [2.2, 0.0, 2.5]
target_m = [4.5, 0.0, 0.0]
width = 640
height = 480
hfov_deg = 70.0
fps = 10.0
spin_spot = { x = 3.6, y = 0.0, yaw_deg = 0.0 }
"""
"""A camera 2.8 m from the workshop's x = 5 m wall, looking at it: there a pixel is about
1.3 cm of floor, where cam1's nearest walls are 4.5 m away and a pixel 3 cm and more."""


@pytest.fixture(scope="module")
def wall_site(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(world, slab URDF, its bundle) of the workshop seen by `WALL_CAMERA` alone."""
    folder = tmp_path_factory.mktemp("wall")
    room = default_world_path().read_text().split("[[cameras]]")[0]
    world = folder / "wall.toml"
    world.write_text(room + WALL_CAMERA)
    urdf, bundle = write_standin(folder / "standin", world)
    return world, urdf, bundle.root


@pytest.mark.slow
def test_the_footprint_controller_drives_to_5cm_from_a_wall_without_contact(
    wall_site: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    """Fig. 1: where the camera places the robot to a couple of centimetres."""
    world, urdf, bundle = wall_site
    # just the Fig. 1 goal, through the crop model (the stand-in bundle has one)
    loop = LoopSettings(goals=0, timeout_s=30.0, stuck_s=5.0, crops=True)
    # no margin beyond the measured pose error (about 2 px): the slab's collision shapes
    # are its visual outline, so nothing the camera cannot see needs room
    planner = PlannerConfig(margin_m=0.0)
    result = run_reach(
        bundle,
        str(urdf),
        world_path=world,
        camera="cam1",
        settings=COARSE,
        planner=planner,
        loop=loop,
    )
    s = result.summary
    for name in ("footprint", "box"):
        c = s["controllers"][name]
        assert c["goals"] == 1 and c["collisions"] == 0 and c["min_clearance_m"] > 0.0
    drive = s["closed_loop"]["controllers"]["footprint"]["drives"][0]
    assert drive["outcome"] == "reached", drive
    assert s["controllers"]["footprint"]["min_clearance_m"] < NEAR_M  # it did go near the wall
    paths = write_reach_report(result, tmp_path / "report")
    assert "goals reached" in paths["table"].read_text()
    assert paths["picture"].stat().st_size > 10_000
