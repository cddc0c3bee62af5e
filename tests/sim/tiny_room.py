"""A tiny room and a box robot with collision shapes, for the contact and reach tests."""

from __future__ import annotations

from pathlib import Path

from nerfoot.sim.config import WorldConfig, load_world_config

COLLISION_BOX_URDF = """<?xml version="1.0"?>
<robot name="crate">
  <link name="base">
    <visual>
      <origin xyz="0 0 0.2"/>
      <geometry><box size="0.5 0.3 0.4"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.2"/>
      <geometry><box size="0.5 0.3 0.4"/></geometry>
    </collision>
  </link>
</robot>
"""
"""A 0.5 x 0.3 x 0.4 m crate centred on its spin axis, its collision box its visual one."""

HALF_LENGTH_M, HALF_WIDTH_M = 0.25, 0.15

TINY_ROOM = """
name = "tiny"
[room]
corners_m = [[-1.5, -1.2], [1.5, -1.2], [1.5, 1.2], [-1.5, 1.2]]
wall_height_m = 1.5
[[furniture]]
kind = "box"
position_m = [0.9, 0.6]
size_m = [0.6, 0.4, 0.8]
[[cameras]]
name = "top"
position_m = [0.0, -2.0, 2.5]
target_m = [0.0, 0.0, 0.0]
width = 200
height = 150
hfov_deg = 90.0
spin_spot = { x = 0.0, y = 0.0, yaw_deg = 0.0 }
"""
"""A 3 m x 2.4 m room with a cabinet in its +x, +y corner, one camera seeing all of it."""


def write_crate(folder: Path) -> Path:
    """`COLLISION_BOX_URDF` in `folder`; its path."""
    path = folder / "crate.urdf"
    path.write_text(COLLISION_BOX_URDF)
    return path


def tiny_room(folder: Path) -> tuple[Path, WorldConfig]:
    """`TINY_ROOM` written in `folder`: its path and its parsed config."""
    path = folder / "tiny.toml"
    path.write_text(TINY_ROOM)
    return path, load_world_config(path)
