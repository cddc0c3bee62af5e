"""Shared fixtures for the simulator tests: a box robot whose footprint is known exactly."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

BOX_URDF = """<?xml version="1.0"?>
<robot name="boxbot">
  <link name="base">
    <visual>
      <origin xyz="0.05 -0.02 0.15"/>
      <geometry><box size="0.6 0.4 0.3"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material>
    </visual>
  </link>
</robot>
"""
"""A 0.6 x 0.4 x 0.3 m box whose centre is 5 cm ahead of and 2 cm right of its spin axis."""

BOX_EXTENT = (-0.25, 0.35, -0.22, 0.18)


@pytest.fixture(scope="session")
def box_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("robots") / "boxbot.urdf"
    path.write_text(BOX_URDF)
    return path


PAINTED_URDF = """<?xml version="1.0"?>
<robot name="paintbot">
  <material name="speckled"><color rgba="1 1 1 1"/><texture filename="blobs.png"/></material>
  <link name="base">
    <visual>
      <origin xyz="0 0 0.2"/>
      <geometry><box size="0.7 0.5 0.3"/></geometry>
      <material name="speckled"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0.45"/>
      <geometry><box size="0.2 0.3 0.2"/></geometry>
      <material name="plain"><color rgba="0.2 0.5 0.8 1"/></material>
    </visual>
  </link>
</robot>
"""
"""A box robot painted with random discs (the features SfM needs), under a plain box."""


def painted_capture(folder: Path) -> Path:
    """A 40-frame capture of the painted box (`write_painted_box`), close enough for SfM:
    the robot with features enough to register in COLMAP; the capture's folder."""
    # imported here: the gateway's environment (no pybullet) collects this conftest too
    from nerfoot.sim.capture import Placement, generate_capture

    capture = folder / "painted"
    generate_capture(
        capture,
        robot=str(write_painted_box(folder)),
        frames=40,
        seed=2,
        placement=Placement(distance_m=1.6, height_m=1.5),
    )
    return capture


def write_painted_box(folder: Path) -> Path:
    """`PAINTED_URDF` and its texture in `folder`; the URDF's path."""
    rng = np.random.default_rng(5)
    texture = np.full((1024, 1024, 3), 128, np.uint8)
    for _ in range(1500):
        centre = (int(rng.integers(0, 1024)), int(rng.integers(0, 1024)))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        cv2.circle(texture, centre, int(rng.integers(6, 40)), colour, -1)
    cv2.imwrite(str(folder / "blobs.png"), texture)
    path = folder / "paintbot.urdf"
    path.write_text(PAINTED_URDF)
    return path
