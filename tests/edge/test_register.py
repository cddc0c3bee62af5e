"""Registration from the robot itself, on track logs made to measure: pose pairs across
cameras that never share a frame time, the rigid fit of each overlap, and the chain to a
camera that does not overlap the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge_runtime.config import PlannerConfig
from edge_runtime.planner.goals import Goal
from edge_runtime.register.pairs import pair_poses
from edge_runtime.register.tracks import chain, overlaps
from edge_runtime.robot_planners import Planning
from nerfoot.errors import InputError
from nerfoot.formats.site import Site, SiteCamera
from nerfoot.formats.tracks import TrackRecord
from nerfoot.geometry import Footprint, Pose2D

pytestmark = pytest.mark.gateway

FRAMES = {  # T_world_floor of each camera: the world is cam "a"'s floor frame
    "a": Pose2D(0.0, 0.0, 0.0),
    "b": Pose2D(2.5, 0.4, math.radians(35.0)),
    "c": Pose2D(5.0, -0.3, math.radians(-120.0)),
}
VIEWS = {"a": (-1.0, 2.6), "b": (1.0, 4.6), "c": (3.6, 7.0)}
"""the stretch of world x each camera sees: a and c never see the robot at once"""
OFFSET_S = {"a": 0.0, "b": 0.043, "c": 0.071}
"""each camera's frame clock against a's: no two cameras share a frame time"""


def _world(t: float) -> Pose2D:
    """The robot weaving along x at about 0.3 m/s."""
    return Pose2D(-0.8 + 0.3 * t, 0.6 * math.sin(0.5 * t), math.atan2(0.3 * math.cos(0.5 * t), 0.3))


def _log(
    seconds: float = 27.0, noise_m: float = 0.005, wrong: float = 0.05, seed: int = 0
) -> list[TrackRecord]:
    rng = np.random.default_rng(seed)
    records = []
    for cam, G in FRAMES.items():
        for t in np.arange(OFFSET_S[cam], seconds, 0.1):
            world = _world(float(t))
            lo, hi = VIEWS[cam]
            if not lo <= world.x <= hi:
                continue
            p = G.inverse().compose(world)
            dx, dy = rng.normal(0.0, noise_m, 2)
            if rng.random() < wrong:  # a wrong component, 40 cm off
                dx += 0.4
            records.append(
                TrackRecord(
                    t=1e9 + float(t),
                    camera=cam,
                    robot="r1",
                    x=p.x + dx,
                    y=p.y + dy,
                    yaw=p.yaw,
                    confidence=0.9,
                )
            )
    return records


def _error(T: Pose2D, truth: Pose2D) -> tuple[float, float]:
    turn = math.atan2(math.sin(T.yaw - truth.yaw), math.cos(T.yaw - truth.yaw))
    return math.hypot(T.x - truth.x, T.y - truth.y), abs(math.degrees(turn))


def test_poses_are_paired_at_the_same_moment_by_interpolation() -> None:
    pairs = pair_poses(_log(noise_m=0.0, wrong=0.0), "a", "b")
    assert len(pairs) > 20
    # without outliers and noise, each pair is one pose: carried a -> world -> b they agree
    T_b_a = FRAMES["b"].inverse().compose(FRAMES["a"])
    carried = T_b_a.apply(pairs.poses_a[:, :2])
    error = np.linalg.norm(carried - pairs.poses_b[:, :2], axis=1)
    assert error.max() < 0.002  # the 43 ms offset at 0.3 m/s would be 1.3 cm unpaired


def test_cameras_are_chained_to_the_reference_through_their_overlaps() -> None:
    records = _log()
    found = overlaps(records, ["a", "b", "c"])
    assert {o.cameras for o in found} == {("a", "b"), ("b", "c")}
    assert all(o.refused is None for o in found)
    placed = chain(found, "a")
    assert placed["a"].method == "reference"
    assert placed["c"].via == "b" and placed["c"].method == "tracks"
    for cam in ("b", "c"):
        metres, degrees = _error(placed[cam].T_site_floor, FRAMES[cam])
        assert metres < 0.01 and degrees < 0.3
        residuals = placed[cam].residuals
        assert residuals is not None and residuals.rms_m < 0.01
        assert residuals.inliers < residuals.correspondences  # the wrong components dropped


def test_a_given_reference_pose_carries_the_chain_with_it() -> None:
    offset = Pose2D(10.0, -2.0, math.radians(90.0))
    placed = chain(overlaps(_log(), ["a", "b"]), "a", SiteCamera.of(offset, "markers"))
    metres, degrees = _error(placed["b"].T_site_floor, offset.compose(FRAMES["b"]))
    assert placed["a"].method == "markers" and metres < 0.01 and degrees < 0.3


def test_an_overlap_too_short_is_refused_and_reported() -> None:
    short = [r for r in _log() if r.camera != "c" or r.t < 1e9 + 16.0]
    found = {o.cameras: o for o in overlaps(short, ["a", "b", "c"])}
    refused = found[("b", "c")].refused
    assert refused is not None and "needed" in refused
    assert "c" not in chain(list(found.values()), "a")


def test_a_site_goal_is_carried_into_a_camera_frame_and_refused_without_a_site() -> None:
    goal = Goal.from_json({"frame": "site", "waypoints": [[1.0, 2.0]], "yaw": 0.5})
    assert goal.frame == "site" and goal.camera is None
    T_site_floor = FRAMES["b"]
    there = goal.carried(T_site_floor.inverse(), "b")
    back = T_site_floor.compose(Pose2D(*there.waypoints[0], there.yaw or 0.0))
    assert there.camera == "b" and there.frame == "camera"
    assert math.isclose(back.x, 1.0) and math.isclose(back.y, 2.0) and math.isclose(back.yaw, 0.5)
    with pytest.raises(InputError, match="a site-frame goal names no camera"):
        Goal.from_json({"frame": "site", "camera": "b", "waypoints": [[1.0, 2.0]]})
    planning = Planning(PlannerConfig(), Footprint.rectangle(-0.3, 0.3, -0.2, 0.2), 0.3)
    message = {"frame": "site", "waypoints": [[1.0, 2.0]]}
    assert "needs the gateway's site file" in str(planning.goal_from_message("r1", message, {"b"}))
    site = Site(cameras={"b": SiteCamera.of(T_site_floor, "manual")})
    refused = planning.goal_from_message("r1", message, {"b"}, site)
    assert refused == "none of the robot's cameras is in the site file"
