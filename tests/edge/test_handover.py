"""Two cameras over one corridor: control of a robot hands over from one to the other as it
drives out of the first camera's good view, and it keeps driving to its goal."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.scene import SyntheticScene, default_camera
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.geometry import Pose2D, look_at
from nerfoot.net import free_port
from tests.edge.conftest import FOOTPRINT
from tests.edge.harness import config, link_options, receiver, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

CORRIDOR = [[-0.5, -1.2], [5.5, -1.2], [5.5, 1.2], [-0.5, 1.2]]


def test_handover_between_cameras(
    tmp_path: Path, key_file: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    near, T_near = default_camera()
    T_far = look_at(eye=(1.5, 0.0, 2.6), target=(4.5, 0.0, 0.0))
    bundle = make_synthetic_bundle(
        tmp_path / "bundle", {"near": (near, T_near), "far": (near, T_far)}, FOOTPRINT
    )
    floor = [np.asarray(CORRIDOR, float)]
    world = SyntheticWorld(
        {
            "near": SyntheticScene(near, T_near, floor, FOOTPRINT),
            "far": SyntheticScene(near, T_far, floor, FOOTPRINT),
        },
        {"r1": Pose2D(0.9, 0.0, 0.0)},
    )
    port = free_port()
    raw = make_config("near", bundle__path=str(bundle.root))
    cam = raw["cameras"].pop("cam0")
    for name in ("near", "far"):
        raw["cameras"][name] = {
            **cam,
            "source": name,
            "kind": "synthetic",
            "calibration": name,
            "floor": {"polygons": [CORRIDOR]},
        }
    robot_cfg = raw["robots"]["r1"]
    robot_cfg["options"] = link_options(port)
    robot_cfg["limits"] = {"v_max": 0.8, "w_max": 1.0}
    # both calibrations share one floor frame here, so the goal is the same point in both
    robot_cfg["goals"] = [{"camera": c, "waypoints": [[4.2, 0.0]]} for c in ("near", "far")]
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(config(raw), context={"world": world})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="driving")
        assert d.daemon.handover["r1"].camera == "near"
        wait(lambda: d.daemon.handover["r1"].camera == "far", timeout=15, what="a handover")
        t = time.monotonic()
        wait(lambda: robot.driving(t), what="driving under the far camera")
        wait(lambda: world.poses()["r1"].x > 3.5, timeout=15, what="progress to the goal")
        assert d.daemon.handover["r1"].handovers >= 1
        assert robot.first({"watchdog"}, 0.0) is None
