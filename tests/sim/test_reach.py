"""`nerfoot experiment reach`, static half: admitted floor per controller, judged by contact."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

from edge_runtime.config import PlannerConfig
from edge_runtime.planner import Goal, Limits, Planner
from edge_runtime.robot_planners import planner_params
from nerfoot.cli import main
from nerfoot.formats.bundle import Bundle, load_bundle, write_bundle
from nerfoot.geometry import Footprint, Pose2D, make_transform, rot_z
from nerfoot.geometry.types import Mat4
from nerfoot.sim.contact import collision_overhang_m
from nerfoot.sim.world import SimWorld
from nerfoot.site.reach import (
    CLOSED_LOOP_KEYS,
    ReachSettings,
    box_admits,
    floor_mask,
    footprint_admits,
    run_reach,
    site_floor,
    write_reach_report,
    write_truth_bundle,
)
from tests.sim.tiny_room import HALF_LENGTH_M, HALF_WIDTH_M, tiny_room, write_crate

COARSE = ReachSettings(cell_m=0.1, headings=8)


def _rebundle(
    truth: Path,
    root: Path,
    footprint: Footprint | None = None,
    prefix: str = "",
    floor_offset: Mat4 | None = None,
) -> Bundle:
    """The truth bundle again, with another footprint, its cameras renamed, or its floor
    frame moved by `floor_offset` (a bundle point p is the true floor's floor_offset @ p)."""
    offset = np.eye(4) if floor_offset is None else floor_offset
    spec = json.loads((truth / "bundle.json").read_text())
    loaded = load_bundle(truth, precisions=(), verify_models=False)
    return write_bundle(
        root,
        robot_name="crate",
        footprint=footprint or loaded.footprint,
        height_m=spec["robot"]["height_m"],
        cameras={prefix + n: (c.camera, c.T_cam_floor @ offset) for n, c in loaded.cameras.items()},
        pose_error_px={prefix + n: c.pose_error_px or 0.0 for n, c in loaded.cameras.items()},
        fp32_model=truth / spec["model"]["fp32"],
        int8_model=truth / spec["model"]["int8"],
        input_spec=spec["model"]["input"],
        outputs=spec["model"]["outputs"],
    )


@pytest.fixture(scope="module")
def room(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(world file, crate URDF, truth bundle) of the tiny room."""
    folder = tmp_path_factory.mktemp("reach")
    world, _ = tiny_room(folder)
    crate = write_crate(folder)
    write_truth_bundle(folder / "bundle", str(crate), world)
    return world, crate, folder / "bundle"


def test_footprint_admits_more_than_box_and_nothing_unsafe(room: tuple[Path, Path, Path]) -> None:
    world, crate, bundle = room
    result = run_reach(bundle, str(crate), world_path=world, settings=COARSE)
    s = result.summary
    fp, box = s["controllers"]["footprint"], s["controllers"]["box"]
    assert fp["admissible_floor_m2"] > box["admissible_floor_m2"] > 0.0
    assert fp["unsafe_admitted"] == 0 and box["unsafe_admitted"] == 0
    # the truth bundle's footprint is the true one: the oracle is the footprint controller
    assert s["oracle"]["admissible_floor_m2"] == fp["admissible_floor_m2"]
    assert s["gain_pct"] == pytest.approx(
        100 * (fp["admissible_floor_m2"] - box["admissible_floor_m2"]) / box["admissible_floor_m2"]
    )
    for key in CLOSED_LOOP_KEYS:
        assert fp[key] is None
    paths = write_reach_report(result, bundle.parent / "report")
    assert "| footprint |" in paths["table"].read_text()
    assert json.loads(paths["results"].read_text())["gain_pct"] == s["gain_pct"]
    assert paths["picture"].stat().st_size > 0


def test_a_footprint_smaller_than_the_robot_is_caught(
    room: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    world, crate, truth = room
    # a bundle whose footprint is 10 cm short of the crate's front: it admits poses where
    # the true crate's front is in a wall, and the contact judge counts them
    short = Footprint.rectangle(-HALF_LENGTH_M, HALF_LENGTH_M - 0.1, -HALF_WIDTH_M, HALF_WIDTH_M)
    bundle = _rebundle(truth, tmp_path / "short", footprint=short)
    result = run_reach(bundle.root, str(crate), world_path=world, settings=COARSE)
    assert result.summary["controllers"]["footprint"]["unsafe_admitted"] > 0
    assert result.summary["oracle"]["unsafe_admitted"] == 0


def test_cli_json_keys(room: tuple[Path, Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    world, crate, bundle = room
    argv = [
        "-q",
        "experiment",
        "reach",
        "--bundle",
        str(bundle),
        "--robot",
        str(crate),
        "--goals",
        "0",
    ]
    assert main([*argv, "--world", str(world), "--seed", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"controllers", "gain_pct", "oracle_gain_pct"} <= set(out)
    assert out["seed"] == 3 and out["grid"]["cell_m"] == 0.05 and out["grid"]["headings"] == 16
    for name in ("footprint", "box"):
        keys = {"admissible_floor_m2", "unsafe_admitted", *CLOSED_LOOP_KEYS}
        assert keys <= set(out["controllers"][name])
        assert out["controllers"][name]["unsafe_admitted"] == 0


def test_cli_bad_bundle_is_one_line_exit_2(
    room: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    world, crate, _ = room
    argv = ["experiment", "reach", "--bundle", str(tmp_path / "none"), "--robot", str(crate)]
    assert main([*argv, "--world", str(world), "--json", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr()
    lines = [line for line in err.err.splitlines() if line.startswith("nerfoot: error")]
    assert len(lines) == 1 and "bundle.json" in lines[0]
    assert err.out == ""
    assert not (tmp_path / "out").exists()


def test_a_bundle_camera_named_after_its_capture_pairs_with_the_world_camera(
    room: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    world, crate, truth = room
    bundle = _rebundle(truth, tmp_path / "renamed", prefix="capture-")
    result = run_reach(bundle.root, str(crate), world_path=world, settings=COARSE)
    assert (result.summary["camera"], result.summary["calibration"]) == ("top", "capture-top")
    argv = ["experiment", "reach", "--bundle", str(bundle.root), "--robot", str(crate)]
    assert main([*argv, "--world", str(world), "--camera", "side"]) == 2
    assert "no camera 'side'" in capsys.readouterr().err


@pytest.mark.parametrize("mode", ["footprint", "box"])
def test_the_grid_checks_are_the_planners_stop_candidate_at_rest(
    room: tuple[Path, Path, Path], mode: str
) -> None:
    world, _, truth = room
    bundle = load_bundle(truth, precisions=(), verify_models=False)
    calib = bundle.camera("top")
    with SimWorld.load(world) as sim, tempfile.TemporaryDirectory() as tmp:
        floor = site_floor(sim, "top", calib, floor_mask(sim, "top", Path(tmp)))
    params = planner_params(PlannerConfig(footprint=mode), 10.0)
    height = bundle.spec.robot.height_m
    planner = Planner(
        bundle.footprint,
        params,
        camera=calib.camera,
        T_cam_floor=calib.T_cam_floor,
        robot_height=height,
    )
    rng = np.random.default_rng(0)
    # poses all over the room, most within a robot's length of a wall or the cabinet
    poses = np.column_stack(
        [rng.uniform(-1.5, 1.5, 60), rng.uniform(-1.2, 1.2, 60), rng.uniform(-np.pi, np.pi, 60)]
    )
    if mode == "footprint":
        ours = footprint_admits(bundle.footprint, floor, poses, params.margin_m)
    else:
        ours = box_admits(bundle.footprint, height, calib, floor, poses)
    goal = Goal.pose(5.0, 5.0)
    limits = Limits(v_max=0.5, w_max=1.0)
    theirs = []
    for x, y, yaw in poses:
        planner.reset()
        result = planner.plan(Pose2D(x, y, yaw), (0.0, 0.0), goal, floor, limits)
        theirs.append(bool(result.safe[result.stop_index]))
    assert ours.tolist() == theirs
    assert 0 < ours.sum() < len(poses)


def test_the_oracle_uses_the_true_camera(room: tuple[Path, Path, Path], tmp_path: Path) -> None:
    world, crate, truth = room
    exact = run_reach(truth, str(crate), world_path=world, settings=COARSE).summary
    tilted = write_truth_bundle(tmp_path / "tilted", str(crate), world, tilt_error_deg=2.0)
    off = run_reach(tilted.root, str(crate), world_path=world, settings=COARSE).summary
    # the bundle's floor moves with its calibration; the oracle's does not
    fp, fp_exact = off["controllers"]["footprint"], exact["controllers"]["footprint"]
    assert fp["admissible_floor_m2"] != fp_exact["admissible_floor_m2"]
    assert off["oracle"] == exact["oracle"]
    assert off["oracle"]["unsafe_admitted"] == 0


def test_a_rigid_offset_of_the_bundle_floor_frame_is_no_collision(
    room: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    world, crate, truth = room
    exact = run_reach(truth, str(crate), world_path=world, settings=COARSE).summary
    offset = make_transform(rot_z(np.radians(2.0)), (0.12, -0.08, 0.0))
    moved = _rebundle(truth, tmp_path / "moved", floor_offset=offset)
    off = run_reach(moved.root, str(crate), world_path=world, settings=COARSE).summary
    # the daemon sees floor and robot through the same calibration: nothing moved for it
    for name in ("footprint", "box"):
        assert off["controllers"][name]["unsafe_admitted"] == 0
        area, area_exact = (s["controllers"][name]["admissible_floor_m2"] for s in (off, exact))
        assert area == pytest.approx(area_exact, rel=0.1)  # the 10 cm grid, shifted


def test_the_collision_overhang_is_what_the_collision_shapes_add_to_the_visible_robot(
    tmp_path: Path,
) -> None:
    crate = write_crate(tmp_path)
    wider = tmp_path / "wider.urdf"
    wider.write_text(
        crate.read_text()
        .replace(
            '<collision>\n      <origin xyz="0 0 0.2"/>\n      <geometry><box size="0.5 0.3 0.4"/>',
            '<collision>\n      <origin xyz="0 0 0.2"/>\n      <geometry><box size="0.6 0.3 0.4"/>',
        )
        .replace('name="crate"', 'name="wider"')
    )
    assert collision_overhang_m(str(crate)) < 0.004  # the outlines' 2 mm rays
    assert collision_overhang_m(str(wider)) == pytest.approx(0.05, abs=0.004)


def test_cli_margin_urdf_adds_the_overhang(
    room: tuple[Path, Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    world, crate, bundle = room
    argv = ["-q", "experiment", "reach", "--bundle", str(bundle), "--robot", str(crate)]
    assert main([*argv, "--world", str(world), "--goals", "0", "--margin", "urdf", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    default = PlannerConfig().margin_m
    assert default < out["planner_margin_m"] < default + 0.004
