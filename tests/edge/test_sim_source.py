"""The pybullet world as a live camera source (needs the sim extra: not a gateway test)."""

from __future__ import annotations

import pytest

from edge_runtime.config import CameraConfig, FloorConfig
from edge_runtime.sources.base import create_source
from nerfoot.geometry import Pose2D

pytest.importorskip("pybullet")
pytestmark = pytest.mark.slow


def test_sim_source_renders_moving_robot() -> None:
    from nerfoot.sim.world import SimWorld

    with SimWorld.load(robots={"r1": "husky"}) as world:
        pose = {"r1": Pose2D(0.0, 0.0, 0.0)}
        cfg = CameraConfig(
            source="sim:cam1",
            kind="sim",
            calibration="cam1",
            floor=FloorConfig(polygons=[[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]]),
            robots=["r1"],
        )
        source = create_source(cfg, {"sim_world": world, "poses": lambda: pose})
        source.open()
        first = source.read()
        pose["r1"] = Pose2D(0.6, 0.3, 1.0)
        second = source.read()
        again = source.read()  # the robot stood still: sensor noise, not the same picture
        source.close()
        cam, _ = world.cameras["cam1"]
        assert first is not None and second is not None
        assert first.shape == (cam.height, cam.width, 3)
        assert (first != second).any()  # the robot moved in the picture
        assert again is not None and (again != second).any()  # never a repeat to the reader
        assert world.robot_pose("r1") == pose["r1"]
