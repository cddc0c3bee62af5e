"""The simulated world: world files, frames, drivable floor, rendering with lens distortion."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point

from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D, apply, invert
from nerfoot.geometry.floor import image_to_floor
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.sim.config import default_world_path, load_world_config
from nerfoot.sim.world import SimWorld


@pytest.fixture(scope="module")
def world(box_urdf: Path) -> Iterator[SimWorld]:
    with SimWorld.load(None, robots={"box": str(box_urdf)}, seed=0) as w:
        yield w


def test_default_world_file_is_valid() -> None:
    config = load_world_config()
    assert [c.name for c in config.cameras] == ["cam1", "cam2"]
    assert any(c.dist != (0.0,) * 5 for c in config.cameras)


def test_world_file_errors_name_the_field(tmp_path: Path) -> None:
    text = default_world_path().read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("hfov_deg = 70.0", "hfov_deg = 70.0\nzoom = 2"))
    with pytest.raises(InputError, match=r"bad\.toml: cameras\.0\.zoom: Extra inputs"):
        load_world_config(bad)
    bad.write_text(text.replace("[room]", "[room\n"))
    with pytest.raises(InputError, match="not valid TOML"):
        load_world_config(bad)
    with pytest.raises(InputError, match="world file is missing"):
        load_world_config(tmp_path / "none.toml")


def test_floor_frames_and_drivable_floor(world: SimWorld) -> None:
    floor = world.drivable_floor("cam2")
    world_polys = world.drivable_floor("cam2", frame="world")
    assert floor and sum(p.area for p in floor) == pytest.approx(sum(p.area for p in world_polys))
    T = world.T_world_floor("cam2")
    for poly in world_polys:
        x, y = poly.representative_point().coords[0]
        fx, fy, _ = apply(invert(T), [[x, y, 0.0]])[0]
        assert any(p.buffer(1e-9).contains(Point(fx, fy)) for p in floor)
    # Furniture is not drivable; the spin spot is.
    for item in world.config.furniture:
        centre = Point(*item.position_m)
        assert not any(p.contains(centre) for p in world_polys)
    spot = world.config.camera("cam2").spin_spot
    assert any(p.contains(Point(spot.x, spot.y)) for p in world_polys)
    assert any(p.contains(Point(0.0, 0.0)) for p in floor)
    # T_cam_floor is the camera over that floor frame.
    _, T_cam_world = world.cameras["cam2"]
    np.testing.assert_allclose(world.T_cam_floor("cam2"), T_cam_world @ T)


def test_drivable_mask(world: SimWorld) -> None:
    mask = world.drivable_mask("cam1")
    cam, T_cam_world = world.cameras["cam1"]
    assert mask.shape == (cam.height, cam.width)
    spot = world.config.camera("cam1").spin_spot
    u, v = cam.project_from(T_cam_world, [[spot.x, spot.y, 0.0]])[0]
    assert mask[round(v), round(u)] == 255
    table = world.config.furniture[0]
    u, v = cam.project_from(T_cam_world, [[*table.position_m, 0.0]])[0]
    assert 0 <= u < cam.width and 0 <= v < cam.height and mask[round(v), round(u)] == 0
    assert 0.2 < (mask > 0).mean() < 0.95


def test_drivable_mask_is_the_floor_the_camera_sees(world: SimWorld) -> None:
    """A pixel showing furniture is never drivable, even where its ray goes on to free floor
    behind it: the ray meets the furniture's top first (issue 31: the box controller's
    image check admitted a robot whose box covered a cabinet's face)."""
    free = world.free_space()
    behind_is_free = 0
    for camera in ("cam1", "cam2"):
        mask = world.drivable_mask(camera)
        cam, T_cam_world = world.cameras[camera]
        for item in world.config.furniture:
            L, D, H = item.size_m
            c, s = math.cos(math.radians(item.yaw_deg)), math.sin(math.radians(item.yaw_deg))
            x0, y0 = item.position_m
            top = [  # points on the top surface, inset from its edges
                [x0 + c * a - s * b, y0 + s * a + c * b, H]
                for a in (-0.4 * L, 0.0, 0.4 * L)
                for b in (-0.4 * D, 0.0, 0.4 * D)
            ]
            for u, v in cam.project_from(T_cam_world, top):
                if not (0 <= u < cam.width - 1 and 0 <= v < cam.height - 1):
                    continue
                assert mask[round(v), round(u)] == 0, (camera, item, u, v)
                x, y = image_to_floor(cam, T_cam_world, np.array([[u, v]]))[0]
                behind_is_free += bool(np.isfinite(x) and free.contains(Point(x, y)))
    assert behind_is_free > 0  # the old rule (ray meets free floor) would have admitted these


def test_poses_in_floor_frame_round_trip(world: SimWorld) -> None:
    world.set_robot_pose("box", Pose2D(0.3, -0.2, 1.0), frame="cam2")
    back = world.robot_pose("box", frame="cam2")
    assert (back.x, back.y, back.yaw) == pytest.approx((0.3, -0.2, 1.0))
    spot = world.config.camera("cam2").spin_spot
    w = world.robot_pose("box")
    assert w.yaw == pytest.approx(1.0 + math.radians(spot.yaw_deg))


@pytest.mark.parametrize("camera", ["cam1", "cam2"])
def test_footprint_lands_under_silhouette(world: SimWorld, camera: str) -> None:
    """The box robot's truth footprint, projected (cam2: with lens distortion), is under it."""
    cam, T_cam_world = world.cameras[camera]
    spot = world.config.camera(camera).spin_spot
    for yaw in (0.0, 1.0, 2.5):
        pose = Pose2D(spot.x, spot.y, yaw)
        world.set_robot_pose("box", pose)
        started = time.perf_counter()
        frame = world.render_frame(camera)
        ms = 1000 * (time.perf_counter() - started)
        sil = frame.segmentation == world.robot_body("box")
        fp = footprint_mask(world.robot_footprint("box"), pose, cam, T_cam_world) > 0
        assert (fp & sil).sum() / fp.sum() > 0.95
        assert frame.bgr.shape == (cam.height, cam.width, 3)
        assert frame.depth.shape == frame.segmentation.shape == (cam.height, cam.width)
        assert (
            frame.depth[sil].max() < frame.depth[~sil].max()
        )  # the robot is nearer than the far wall
    assert ms < 2000  # ~40 ms on an idle core; generous for shared CI machines
