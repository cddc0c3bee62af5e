"""The daemon's track log and registration from it: two synthetic cameras whose bundle
floor frames differ by a known rigid transform, the robot driven through both views, the
daemon logging every accepted pose fit, and `site register` recovering the transform;
then a goal given in the site frame, driven across the handover."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from edge_runtime.config import load_config
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.perception.pose import Observation
from edge_runtime.register.run import from_tracks
from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.scene import SyntheticScene, default_camera
from edge_runtime.synthetic.world import SyntheticWorld
from edge_runtime.track_log import TrackLog
from nerfoot.formats.tracks import read_track_log
from nerfoot.geometry import Pose2D, look_at
from nerfoot.net import free_port
from tests.edge.conftest import FOOTPRINT
from tests.edge.harness import config, link_options, receiver, wait, write_toml

pytestmark = pytest.mark.gateway

CORRIDOR = [[-0.5, -1.2], [5.5, -1.2], [5.5, 1.2], [-0.5, 1.2]]
FAR_FLOOR = Pose2D(1.0, 0.5, math.radians(20.0))
"""the far camera's bundle floor frame in the near one's (the world here)"""


@pytest.mark.slow
def test_the_daemon_logs_tracks_that_register_its_cameras(
    tmp_path: Path, key_file: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    near, T_near = default_camera()
    T_far = look_at(eye=(1.5, 0.0, 2.6), target=(4.5, 0.0, 0.0))
    G = np.eye(4)
    G[:2, :2], G[:2, 3] = FAR_FLOOR.matrix()[:2, :2], (FAR_FLOOR.x, FAR_FLOOR.y)
    bundle = make_synthetic_bundle(
        tmp_path / "bundle", {"near": (near, T_near), "far": (near, T_far @ G)}, FOOTPRINT
    )
    floor = [np.asarray(CORRIDOR, float)]
    world = SyntheticWorld(
        {
            "near": SyntheticScene(near, T_near, floor, FOOTPRINT),
            "far": SyntheticScene(near, T_far, floor, FOOTPRINT),
        },
        {"r1": Pose2D(1.2, -0.3, 0.1)},
    )
    port = free_port()
    log = tmp_path / "tracks.jsonl"
    raw = make_config("near", bundle__path=str(bundle.root), track_log=str(log))
    cam = raw["cameras"].pop("cam0")
    floors = {"near": CORRIDOR, "far": FAR_FLOOR.inverse().apply(CORRIDOR).tolist()}
    for name in ("near", "far"):
        raw["cameras"][name] = {
            **cam,
            "source": name,
            "kind": "synthetic",
            "calibration": name,
            "floor": {"polygons": [floors[name]]},  # in each camera's floor frame
        }
    raw["robots"]["r1"]["options"] = link_options(port)
    raw["robots"]["r1"]["goals"] = []
    with (
        receiver("r1", key_file, port),  # the commands reach a robot, the test drives it
        DaemonThread(EdgeDaemon(config(raw), context={"world": world})) as d,
    ):
        wait(lambda: d.daemon.handover["r1"].camera == "near", what="the robot tracked")
        world.apply("r1", 0.6, 0.12)  # a gentle arc through both views
        wait(lambda: world.poses()["r1"].x > 4.3, timeout=15, what="the drive through")
        world.apply("r1", 0.0, 0.0)
        time.sleep(0.2)
    records = read_track_log(log)
    assert {r.camera for r in records} == {"near", "far"} and {r.robot for r in records} == {"r1"}
    config_path = write_toml(tmp_path / "gateway.toml", raw)
    result = from_tracks(config_path, [log], reference="near")
    assert result.unregistered == {}
    found = result.registered["far"]
    turn = math.degrees(found.T_site_floor.yaw - FAR_FLOOR.yaw)
    assert math.hypot(found.x - FAR_FLOOR.x, found.y - FAR_FLOOR.y) < 0.03 and abs(turn) < 0.5
    assert found.via == "near" and found.residuals is not None
    assert found.residuals.inliers >= 20
    result.write()  # site.toml beside the config: the next daemon reads it
    _drive_to_a_site_goal(config_path, key_file, port, scenes=world.scenes)


def _drive_to_a_site_goal(
    config_path: Path, key_file: Path, port: int, scenes: dict[str, SyntheticScene]
) -> None:
    """A goal in the site frame, from near's view into far's: set in both cameras' floor
    frames, reached across the handover, and the robot's site pose under far the truth's.
    (On the way the site pose jumps up to 17 cm at the handover: far takes control while
    the robot is partly below its picture's edge, and fits what it sees of it.)"""
    world = SyntheticWorld(scenes, {"r1": Pose2D(1.0, 0.0, 0.0)})
    goal = (4.0, 0.2)
    with (
        receiver("r1", key_file, port, world),
        DaemonThread(EdgeDaemon(load_config(config_path), context={"world": world})) as d,
    ):
        assert d.daemon.site is not None
        wait(lambda: d.daemon.handover["r1"].camera == "near", what="the robot tracked")
        d.call(d.daemon._on_goal, "r1", {"frame": "site", "waypoints": [list(goal)]})
        planning = d.daemon.planning
        assert planning is not None
        far = wait(lambda: planning.goal_json("r1", "far"), what="the goal in far's frame")
        expected = d.daemon.site.to_floor("far", Pose2D(*goal, 0.0))  # the registered frame
        assert (
            math.hypot(far["waypoints"][0][0] - expected.x, far["waypoints"][0][1] - expected.y)
            < 1e-9
        )

        def reached_under_far() -> bool:
            status = d.daemon.robot_status("r1", time.monotonic())
            return bool(status["camera"] == "far" and status["stopped"] == "goal_reached")

        wait(reached_under_far, timeout=20, what="the site goal reached under the far camera")
        time.sleep(0.3)  # at rest: the track catches up with the truth
        there = d.daemon.robot_status("r1", time.monotonic())["site_pose"]
    end = world.poses()["r1"]
    assert math.hypot(end.x - goal[0], end.y - goal[1]) < 0.2  # the goal's 0.15 m, and lag
    assert math.hypot(there["x"] - end.x, there["y"] - end.y) < 0.03  # far's site pose: true


def _observation(t: float) -> Observation:
    return Observation(
        "cam0", t, Pose2D(1.0, 2.0, 0.5), 0.9, np.zeros((0, 2)), np.zeros((0, 2)), 100
    )


def test_the_log_keeps_order_and_a_failed_write_stops_it_with_one_error(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "logs" / "tracks.jsonl"
    log = TrackLog(path)
    now = time.monotonic()
    for k in range(50):
        log.record("r1", _observation(now + 0.01 * k))
    log.close()
    records = read_track_log(path)
    assert [r.t for r in records] == sorted(r.t for r in records) and len(records) == 50
    assert abs(records[0].t - time.time()) < 5.0  # capture times on the wall clock
    blocked = tmp_path / "file"
    blocked.write_text("")
    broken = TrackLog(blocked / "tracks.jsonl")  # its folder cannot be made
    for k in range(3):
        broken.record("r1", _observation(now + k))
    broken.close()
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert len(errors) == 1 and "no more records are written" in errors[0].getMessage()
