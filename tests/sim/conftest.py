"""Shared fixtures for the simulator tests: a box robot whose footprint is known exactly."""

from __future__ import annotations

from pathlib import Path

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
