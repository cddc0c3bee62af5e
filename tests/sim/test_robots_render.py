"""The renderer agrees with our camera model, and truth footprints match the robots' URDFs."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from nerfoot.errors import InputError
from nerfoot.geometry import Camera, look_at, mask_iou
from nerfoot.geometry.polygon import rasterize
from nerfoot.geometry.transforms import apply, make_transform, rot_z
from nerfoot.sim.render import Light, render
from nerfoot.sim.robots import load_body, robot_model
from tests.sim.conftest import BOX_EXTENT, write_painted_box


@pytest.mark.parametrize(("width", "height"), [(640, 480), (320, 240)])
def test_render_lines_up_with_camera_project(width: int, height: int) -> None:
    """Random flat boxes: the silhouette sits where `Camera.project` puts the box."""
    rng = np.random.default_rng(width)
    client = p.connect(p.DIRECT)
    shifts, ious = [], []
    try:
        for _ in range(12):
            hx, hy = rng.uniform(0.1, 0.5, 2)
            cx, cy = rng.uniform(-0.3, 0.3, 2)
            shape = p.createVisualShape(
                p.GEOM_BOX, halfExtents=[hx, hy, 0.001], physicsClientId=client
            )
            body = p.createMultiBody(
                0, -1, shape, basePosition=[cx, cy, 0.0], physicsClientId=client
            )
            f = width * rng.uniform(0.6, 0.9)
            camera = Camera(
                width, height, f, f, width / 2 + rng.uniform(-9, 9), height / 2 + rng.uniform(-9, 9)
            )
            T = look_at([rng.uniform(1.5, 3), rng.uniform(-1, 1), rng.uniform(1.5, 3)], [0, 0, 0])
            seg = render(client, camera, T, Light()).segmentation == body
            p.removeBody(body, physicsClientId=client)
            top = np.array(
                [[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]]
            )
            px = camera.project_from(T, np.column_stack([top, np.full(4, 0.001)]))
            ref = rasterize(px, width, height) > 0
            ys, xs = np.nonzero(seg)
            ys0, xs0 = np.nonzero(ref)
            shifts.append((xs.mean() - xs0.mean(), ys.mean() - ys0.mean()))
            ious.append(mask_iou(seg, ref))
    finally:
        p.disconnect(client)
    shifts_a = np.asarray(shifts)
    assert np.all(np.abs(shifts_a.mean(axis=0)) < 0.15)  # no systematic offset
    assert np.all(np.abs(shifts_a) < 0.7)  # the renderer snaps vertices to pixels
    assert min(ious) > 0.8 and float(np.mean(ious)) > 0.9  # small boxes at 320 px: edge loss


def test_box_robot_footprint_is_exact(box_urdf: Path) -> None:
    model = robot_model(str(box_urdf))
    x0, x1, y0, y1 = BOX_EXTENT
    lo, hi = model.footprint.points.min(axis=0), model.footprint.points.max(axis=0)
    np.testing.assert_allclose([lo[0], hi[0], lo[1], hi[1]], [x0, x1, y0, y1], atol=0.002)
    assert model.footprint.area == pytest.approx((x1 - x0) * (y1 - y0), rel=0.01)
    assert model.height_m == pytest.approx(0.3, abs=0.003)
    assert model.ground_offset_m == pytest.approx(0.0, abs=0.003)
    assert model.name == "boxbot" and model.wheels == ()


def test_a_urdf_texture_is_painted_on_its_own_visual(tmp_path: Path) -> None:
    # pybullet's importer leaves a box plain whatever its URDF material's texture says.
    urdf = write_painted_box(tmp_path)
    client = p.connect(p.DIRECT)
    try:
        body = load_body(client, urdf)
        camera = Camera(320, 240, 300.0, 300.0, 159.5, 119.5)
        T = look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0))
        frame = render(client, camera, T, Light())
    finally:
        p.disconnect(client)
    assert (frame.segmentation == body).any()

    def patch(x: float, z: float) -> np.ndarray:
        u, v = camera.project_from(T, np.array([[x, 0.0, z]]))[0].round().astype(int)
        return frame.bgr[v - 6 : v + 7, u - 6 : u + 7].reshape(-1, 3).astype(np.float64)

    painted, plain = patch(-0.2, 0.35), patch(0.2, 0.55)
    assert painted.std(axis=0).max() > 20.0
    assert plain.std(axis=0).max() < 3.0 and plain.mean(axis=0)[0] > plain.mean(axis=0)[2]


def test_a_missing_urdf_texture_names_the_link(tmp_path: Path) -> None:
    urdf = write_painted_box(tmp_path)
    (tmp_path / "blobs.png").unlink()
    client = p.connect(p.DIRECT)
    try:
        with pytest.raises(InputError, match=r"paintbot\.urdf: link 'base': material: texture"):
            load_body(client, urdf)
    finally:
        p.disconnect(client)


def _stl_vertices(path: Path) -> np.ndarray:
    """Vertices of a binary STL (50-byte records after an 84-byte header)."""
    data = path.read_bytes()
    (n,) = struct.unpack_from("<I", data, 80)
    rec = np.frombuffer(
        data,
        dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
        count=n,
        offset=84,
    )
    return rec["v"].reshape(-1, 3).astype(np.float64)


def _husky_plan_extent() -> tuple[np.ndarray, np.ndarray, float]:
    """Plan-view extent of every visual mesh of husky.urdf, from the URDF and STL files alone."""
    urdf = Path(pybullet_data.getDataPath()) / "husky" / "husky.urdf"
    root = ET.parse(urdf).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}  # type: ignore[union-attr]

    def link_pose(link: str) -> np.ndarray:
        if link not in joints:
            return np.eye(4)
        j = joints[link]
        origin = j.find("origin")
        xyz = [
            float(v)
            for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
        ]
        rpy = [
            float(v)
            for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
        ]
        assert abs(rpy[0]) < 1e-9 and abs(rpy[1]) < 1e-9  # husky joints only yaw
        return link_pose(j.find("parent").get("link")) @ make_transform(rot_z(rpy[2]), xyz)  # type: ignore[union-attr]

    pts = []
    wheel_radius = 0.0
    for link in root.findall("link"):
        for visual in link.iter("visual"):
            mesh = visual.find("geometry/mesh")
            assert mesh is not None
            verts = _stl_vertices(urdf.parent / mesh.get("filename", ""))
            pts.append(apply(link_pose(link.get("name", "")), verts))
        cyl = link.find("collision/geometry/cylinder")
        if cyl is not None:
            wheel_radius = float(cyl.get("radius", "0"))
    allp = np.concatenate(pts)
    return allp[:, :2].min(axis=0), allp[:, :2].max(axis=0), wheel_radius


def test_husky_footprint_matches_its_urdf() -> None:
    model = robot_model("husky")
    lo, hi, wheel_radius = _husky_plan_extent()
    fp_lo, fp_hi = model.footprint.points.min(axis=0), model.footprint.points.max(axis=0)
    np.testing.assert_allclose(fp_lo, lo, atol=0.003)
    np.testing.assert_allclose(fp_hi, hi, atol=0.003)
    # Wheels: outer faces at y = +-(0.2854 + 0.1143 / 2) and the wheel fronts are inside.
    assert fp_hi[1] == pytest.approx(0.2854 + 0.1143 / 2, abs=0.003)
    assert fp_hi[0] > 0.256 + wheel_radius
    # It stands on its wheels: root link on the floor, wheel radius 0.17775 at axle height.
    assert model.ground_offset_m == pytest.approx(0.0, abs=0.004)
    assert 0.35 < model.height_m < 0.45
    assert len(model.wheels) == 4
    # Published size: 990 x 670 mm; its outline is not a rectangle (wheels, bumpers).
    assert fp_hi[0] - fp_lo[0] == pytest.approx(0.99, abs=0.01)
    assert 0.5 < model.footprint.area < 0.99 * 0.685
