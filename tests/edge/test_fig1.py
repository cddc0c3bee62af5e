"""The paper's Fig. 1 in closed loop: a robot sent at a wall is stopped (or turned) before
its footprint leaves the drivable floor; the bounding-box check stops it earlier.

Full daemon path with real parts: synthetic camera -> bundle in onnxruntime -> pose fit ->
tracker -> planner -> safety -> zenoh on 127.0.0.1 -> drivers Receiver -> kinematic robot.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from shapely.geometry import Polygon

from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.scene import SyntheticScene
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.conftest import FLOOR, FOOTPRINT
from tests.edge.harness import config, link_options, receiver, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]


def _drive_at_wall(
    mode: str, scene: SyntheticScene, key_file: Path, make_config: Callable[..., dict[str, Any]]
) -> tuple[float, float]:
    """(closest front-to-wall gap, largest footprint area off the floor) over the run."""
    world = SyntheticWorld({"cam0": scene}, {"r1": Pose2D(0.9, 0.0, 0.0)})
    port = free_port()
    raw = make_config("cam0", planner={"footprint": mode})
    raw["cameras"]["cam0"]["kind"] = "synthetic"
    raw["robots"]["r1"]["options"] = link_options(port)
    raw["robots"]["r1"]["limits"] = {"v_max": 0.8, "w_max": 1.0}
    raw["robots"]["r1"]["goals"] = [{"camera": "cam0", "waypoints": [[4.5, 0.0]]}]
    floor = Polygon(FLOOR)
    worst_gap, off_floor = 10.0, 0.0
    done = threading.Event()

    def sample() -> None:
        nonlocal worst_gap, off_floor
        while not done.is_set():
            pose = world.poses()["r1"]
            outline = Polygon(FOOTPRINT.at(pose))
            worst_gap = min(worst_gap, 3.0 - max(x for x, _ in outline.exterior.coords))
            off_floor = max(off_floor, outline.difference(floor).area)
            time.sleep(0.005)

    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(config(raw), context={"world": world})) as d,
    ):
        sampler = threading.Thread(target=sample)
        sampler.start()
        wait(lambda: robot.driving(0.0), what="driving")
        # until it has been still (stopped, or no longer closing in) for a while
        last = [world.poses()["r1"], time.monotonic()]

        def settled() -> bool:
            p = world.poses()["r1"]
            if abs(p.x - last[0].x) > 0.005:
                last[:] = [p, time.monotonic()]
            return time.monotonic() - last[1] > 0.8

        wait(settled, timeout=15.0, what="the robot to settle")
        done.set()
        sampler.join()
        # stopped, or turning in place: either way no longer closing in on the wall
        assert (
            d.daemon.channels["r1"].stop_reason is not None or abs(world.velocity("r1")[0]) < 0.05
        )
    return worst_gap, off_floor


def test_footprint_stops_at_wall_box_stops_earlier(
    scene: SyntheticScene, key_file: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    gap_fp, off_fp = _drive_at_wall("footprint", scene, key_file, make_config)
    gap_box, off_box = _drive_at_wall("box", scene, key_file, make_config)
    assert off_fp < 1e-3 and off_box < 1e-3  # never over the edge (1e-3 m^2 of fit noise)
    assert gap_fp < 0.35  # the footprint check uses the floor up to the wall
    assert gap_box > gap_fp + 0.15  # the box overlaps the wall in the image long before
    print(f"gap to wall: footprint {gap_fp:.3f} m, box {gap_box:.3f} m")
