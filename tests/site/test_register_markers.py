"""Registration from floor markers: ArUco markers drawn on the simulated room's floor in
each camera's picture through its true geometry, found, taken to its floor frame through
the calibration and fitted; against the truth, each camera's floor frame in the world.
And `nerfoot site register` as a process on a gateway config of that room, both ways."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from edge_runtime.register.markers import register_view
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.markers import MarkerLayout
from nerfoot.formats.site import load_site
from nerfoot.formats.tomlfile import write_toml
from nerfoot.formats.tracks import TrackRecord
from nerfoot.geometry import Pose2D
from nerfoot.sim.markers import draw_floor_markers
from nerfoot.sim.world import SimWorld
from nerfoot.site.config import SitePlan, site_config
from nerfoot.site.frames import true_calibration
from nerfoot.site.reach import write_truth_bundle
from nerfoot.site.standin import slab_urdf

LAYOUT = MarkerLayout.model_validate(
    {
        "format": "nerfoot-markers/1",
        "markers": {
            0: {"x": 0.0, "y": 0.0, "yaw_deg": 10.0, "side_m": 0.3},
            1: {"x": -1.2, "y": -0.8, "yaw_deg": 45.0, "side_m": 0.3},
            2: {"x": 1.0, "y": -1.3, "yaw_deg": -30.0, "side_m": 0.3},
            3: {"x": -0.6, "y": 1.2, "yaw_deg": 170.0, "side_m": 0.3},
        },
    }
)
"""Four markers (the site frame is the world's), all in view of cam1 and cam2."""


def _floor(world: SimWorld, camera: str) -> Pose2D:
    T = world.T_world_floor(camera)
    return Pose2D(float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0]))


def pictures(world: SimWorld, folder: Path) -> dict[str, Path]:
    """Each camera's picture of the room with the layout's markers on its floor."""
    out = {}
    for cam in ("cam1", "cam2"):
        truth = true_calibration(world, cam)
        image = draw_floor_markers(
            world.render(cam),
            truth.camera,
            truth.T_cam_floor,
            _floor(world, cam),
            LAYOUT,
            floor_mask=world.drivable_mask(cam),
        )
        out[cam] = folder / f"{cam}.png"
        cv2.imwrite(str(out[cam]), image)
    return out


def test_markers_place_each_camera_within_a_centimetre(tmp_path: Path) -> None:
    with SimWorld.load(None) as world:
        for cam, path in pictures(world, tmp_path).items():
            view = register_view(cam, cv2.imread(str(path)), true_calibration(world, cam), LAYOUT)
            assert view.refused is None and view.fit is not None, view.refused
            assert view.found == (0, 1, 2, 3)
            found, truth = view.fit.transform, _floor(world, cam)
            turn = math.atan2(math.sin(found.yaw - truth.yaw), math.cos(found.yaw - truth.yaw))
            assert math.hypot(found.x - truth.x, found.y - truth.y) < 0.01
            assert abs(math.degrees(turn)) < 0.3
            assert view.fit.inlier_count == 16 and view.fit.rms_m < 0.01


def test_a_picture_without_markers_is_refused_with_the_reason() -> None:
    with SimWorld.load(None) as world:
        view = register_view("cam1", world.render("cam1"), true_calibration(world, "cam1"), LAYOUT)
    assert view.fit is None and view.refused == "no marker of the layout in view"


@pytest.fixture(scope="module")
def gateway(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gateway config of the simulated room (cam1, cam2) on a bundle of its truth."""
    folder = tmp_path_factory.mktemp("gateway")
    (folder / "slab.urdf").write_text(slab_urdf())
    root = folder / "bundle"
    write_truth_bundle(root, str(folder / "slab.urdf"), pose_error_px=None)
    links = {"robot": {"connect": ["tcp/127.0.0.1:7447"], "listen": []}}
    with SimWorld.load(None) as world:
        raw = site_config(
            world, load_bundle(root), SitePlan({"robot": ("cam1", "cam2")}), folder, links
        )
        pictures(world, folder)
    write_toml(folder / "gateway.toml", raw)
    (folder / "markers.toml").write_text(
        'format = "nerfoot-markers/1"\n[markers]\n'
        + "".join(
            f"{i} = {{x = {m.x}, y = {m.y}, yaw_deg = {m.yaw_deg}, side_m = {m.side_m}}}\n"
            for i, m in LAYOUT.markers.items()
        )
    )
    return folder / "gateway.toml"


@pytest.mark.process
def test_site_register_writes_the_site_file_beside_the_config(gateway: Path) -> None:
    folder = gateway.parent
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "nerfoot.cli",
            "-q",
            "site",
            "register",
            "--config",
            str(gateway),
            "--markers",
            str(folder / "markers.toml"),
            "--picture",
            f"cam1={folder / 'cam1.png'}",
            "--picture",
            f"cam2={folder / 'cam2.png'}",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["unregistered"] == {} and report["markers"]["cam1"]["found"] == [0, 1, 2, 3]
    site = load_site(folder / "site.toml")
    with SimWorld.load(None) as world:
        truth = _floor(world, "cam2")
    found = site.camera("cam2").T_site_floor
    assert site.camera("cam2").method == "markers"
    assert math.hypot(found.x - truth.x, found.y - truth.y) < 0.01


@pytest.mark.process
def test_site_register_refuses_a_bad_layout_in_one_line(gateway: Path, tmp_path: Path) -> None:
    bad = tmp_path / "markers.toml"
    bad.write_text('format = "nerfoot-markers/1"\n[markers]\n7 = {x = 0, y = 0}\n')
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "nerfoot.cli",
            "-q",
            "site",
            "register",
            "--config",
            str(gateway),
            "--markers",
            str(bad),
            "--picture",
            f"cam1={gateway.parent / 'cam1.png'}",
            "--out",
            str(tmp_path / "site.toml"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "markers.7.side_m: Field required" in run.stderr
    assert not (tmp_path / "site.toml").exists()


@pytest.mark.process
def test_site_register_from_tracks_exits_1_for_a_camera_it_cannot_chain(
    gateway: Path, tmp_path: Path
) -> None:
    log = tmp_path / "tracks.jsonl"
    log.write_text(
        "".join(  # the robot seen by cam1 alone
            TrackRecord(
                t=1e9 + 0.1 * k,
                camera="cam1",
                robot="robot",
                x=0.01 * k,
                y=0.0,
                yaw=0.0,
                confidence=0.9,
            ).line()
            for k in range(50)
        )
    )
    out = tmp_path / "site.toml"
    run = subprocess.run(
        [sys.executable, "-m", "nerfoot.cli", "-q", "site", "register", "--config", str(gateway),
         "--tracks", str(log), "--out", str(out), "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 1, run.stderr
    report = json.loads(run.stdout)
    assert report["unregistered"] == {"cam2": "no fitted overlap chains it to the reference"}
    assert load_site(out).camera("cam1").method == "reference"
