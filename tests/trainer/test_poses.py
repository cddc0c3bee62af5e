"""Stage poses: spin model, circle fit, nerfstudio export, evaluation, fallback end to end."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.capture import load_capture, load_truth
from nerfoot.geometry import Camera, invert, look_at, make_transform, rotvec_to_matrix
from nerfoot.sim.capture import Placement, generate_capture
from tests.sim.conftest import painted_capture
from trainer.nerf.config import NerfSettings
from trainer.nerf.floor import height_per_row
from trainer.nerfstudio import transform_matrix, transforms
from trainer.pipeline.runner import run_pipeline
from trainer.pipeline.stage import Progress, StageContext
from trainer.poses.circle import fit_circle
from trainer.poses.evaluate import evaluate_poses
from trainer.poses.photometric import spin_model_of
from trainer.poses.refine import along_valley, geometry_params, model_from_params
from trainer.poses.sfm import SfmResult, pair_list
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.spin import SpinModel
from trainer.poses.stage import PosesStage


def _model(n: int = 36, tilt_deg: float = 35.0, height: float = 2.5) -> SpinModel:
    angles = {f: 0.3 + 2 * np.pi * f / n + 0.05 * np.sin(f) for f in range(n)}
    return model_from_params(np.array([np.deg2rad(tilt_deg), 0.02, 3.0, 0.2]), height, angles)


def test_spin_model_geometry() -> None:
    m = _model()
    assert m.camera_height == pytest.approx(2.5)
    assert np.degrees(m.tilt) == pytest.approx(35.0, abs=1.5)
    T = m.shifted_angles(-m.angles[0]).T_cam_robot(0)
    centre = invert(T)[:3, 3]
    # Heading 0: the robot's x axis points at the camera, which is 2.5 m above the floor.
    assert centre[2] == pytest.approx(2.5)
    assert centre[0] > 0 and abs(centre[1]) < 1e-9
    np.testing.assert_allclose(geometry_params(m), [np.deg2rad(35.0), 0.02, 3.0, 0.2], atol=1e-9)


def test_spin_model_of_poses_gives_the_same_poses() -> None:
    """The photometric refinement's poses come back as a spin model, exactly."""
    m = _model()
    frames = sorted(m.angles)
    back = spin_model_of(np.stack([m.T_cam_robot(f) for f in frames]), frames)
    for f in (0, 7, 35):
        np.testing.assert_allclose(back.T_cam_robot(f), m.T_cam_robot(f), atol=1e-9)
    np.testing.assert_allclose(back.up, m.up, atol=1e-12)


def test_a_row_of_height_is_measured_where_the_robot_stands() -> None:
    """The floor agreement bound is in image rows: a far, low camera's row holds more."""
    focal = 381.0
    for eye in ((4.4, 0.0, 2.7), (-1.5, 2.4, 2.5)):
        T = look_at(eye, (0.0, 0.0, 0.0))
        turned = T @ make_transform(rotvec_to_matrix([0.0, 0.0, 0.7]), np.zeros(3))
        per_row = height_per_row(np.stack([T, turned]), focal)
        dz = 0.01
        top, bottom = (T[:3, :3] @ np.array([0.0, 0.0, z]) + T[:3, 3] for z in (dz, 0.0))
        rows = focal * (bottom[1] / bottom[2] - top[1] / top[2])
        assert per_row == pytest.approx(dz / rows, rel=0.01)


def test_valley_start_keeps_the_axis_image_ray_and_the_camera_height() -> None:
    m = _model()
    v = along_valley(m, np.deg2rad(2.0))
    tilt, roll, _, _ = geometry_params(v)
    assert tilt == pytest.approx(np.deg2rad(37.0)) and roll == pytest.approx(0.02)
    assert v.camera_height == pytest.approx(2.5)
    ray = m.axis_floor / np.linalg.norm(m.axis_floor)
    np.testing.assert_allclose(v.axis_floor / np.linalg.norm(v.axis_floor), ray, atol=1e-12)
    assert np.linalg.norm(v.axis_floor) < np.linalg.norm(m.axis_floor)


def test_circle_fit_recovers_the_spin_from_a_similar_reconstruction() -> None:
    m = _model()
    Q = rotvec_to_matrix([0.3, -1.1, 0.4])
    s, c = 0.37, np.array([0.2, -0.1, 0.5])
    R, t = {}, {}
    for f in m.angles:
        T = m.T_cam_robot(f)
        R[f] = T[:3, :3] @ Q
        t[f] = (T[:3, :3] @ c + T[:3, 3]) / s
    points = np.array([invert(make_transform(Q, c))[:3, :3] @ (np.array([0.1, 0.0, 0.2]) - c) / s])
    fit = fit_circle(SfmResult(R=R, t=t, points=points))
    assert fit.residual_rel < 1e-9 and fit.arc_deg > 300
    assert float(fit.model.up @ m.up) == pytest.approx(1.0, abs=1e-9)
    d_true = np.unwrap([m.angles[f] - m.angles[0] for f in m.angles])
    d_fit = np.unwrap([fit.model.angles[f] - fit.model.angles[0] for f in m.angles])
    np.testing.assert_allclose(d_fit, d_true, atol=1e-9)
    # The fitted axis is the true one seen at SfM scale: same line through the camera.
    a = fit.model.axis_floor - (fit.model.axis_floor @ m.up) * m.up
    b = m.axis_floor - (m.axis_floor @ m.up) * m.up
    np.testing.assert_allclose(a / np.linalg.norm(a), b / np.linalg.norm(b), atol=1e-9)


def test_a_shadow_speck_under_the_silhouette_is_not_its_bottom() -> None:
    # The floor is placed through the silhouettes' lowest pixels: a few pixels of cast
    # shadow taken for robot under a wheel must not pull it down.
    mask = np.zeros((1, 60, 80), dtype=bool)
    mask[0, 10:40, 20:60] = True
    mask[0, 40:44, 30:32] = True
    camera = Camera(width=80, height=60, fx=100.0, fy=100.0, cx=39.5, cy=29.5)
    sil = Silhouettes(mask, camera)
    assert sil.bottom_pixels(0, open_px=0)[:, 1].max() == 43.5
    assert sil.bottom_pixels(0)[:, 1].max() <= 40.5


def test_pairs_are_sequential_plus_one_turn_apart() -> None:
    pairs = pair_list(list(range(40)), overlap=2, period=20.0)
    assert (0, 1) in pairs and (0, 2) in pairs and (0, 3) not in pairs
    assert (0, 20) in pairs and (5, 26) in pairs and (0, 40) not in pairs


def test_nerfstudio_transform_is_camera_to_world_in_opengl_axes() -> None:
    T_cam_world = look_at([2.0, 1.0, 2.5], [0.0, 0.0, 0.2])
    c2w = transform_matrix(T_cam_world)
    np.testing.assert_allclose(c2w[:3, 3], [2.0, 1.0, 2.5], atol=1e-12)
    forward = np.array([-2.0, -1.0, -2.3]) / np.linalg.norm([2.0, 1.0, 2.3])
    np.testing.assert_allclose(-c2w[:3, 2], forward, atol=1e-12)  # OpenGL looks down -z
    assert c2w[2, 1] > 0  # image up (OpenGL +y) points up in the world


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cap") / "husky"
    generate_capture(out, frames=36, seed=7, placement=Placement(width=320, height=240))
    return out


def test_evaluation_of_the_truth_itself_is_exact(capture: Path, tmp_path: Path) -> None:
    truth = load_truth(capture)
    shutil.copytree(truth.root / "masks", tmp_path / "masks")
    poses = [{"frame": f, "T_cam_robot": T.tolist()} for f, T in truth.poses.items()]
    (tmp_path / "poses.json").write_text(json.dumps(poses))
    r = evaluate_poses(tmp_path, capture / "truth")
    assert r["mask_iou_mean"] == 1.0 and r["posed"] == 36
    assert r["spin_angle_rms_deg"] < 1e-6 and r["camera_tilt_error_deg"] < 1e-4
    assert r["axis_error_m"] < 1e-3 and r["camera_height_error_pct"] < 1e-3
    assert set(r["mask_errors"].values()) == {0.0}
    assert "refined" not in r
    (tmp_path / "field").mkdir()
    (tmp_path / "field" / "poses.json").write_text(json.dumps(poses))
    refined = evaluate_poses(tmp_path, capture / "truth")["refined"]
    assert refined["spin_angle_rms_deg"] < 1e-6 and refined["axis_error_m"] < 1e-3


def test_evaluation_splits_axis_and_mask_errors(capture: Path, tmp_path: Path) -> None:
    """The axis error splits along and across the view; mask errors in and off the edge."""
    truth = load_truth(capture)
    shutil.copytree(truth.root / "masks", tmp_path / "masks")
    grown = tmp_path / "masks" / "000000.png"
    mask = cv2.imread(str(grown), cv2.IMREAD_GRAYSCALE)
    mask = cv2.dilate(mask, np.ones((3, 3), np.uint8))
    cv2.imwrite(str(grown), mask)
    speck = tmp_path / "masks" / "000001.png"
    mask = cv2.imread(str(speck), cv2.IMREAD_GRAYSCALE)
    mask[:4, :4] = 255
    cv2.imwrite(str(speck), mask)
    frames = sorted(truth.poses)
    up = np.mean([truth.poses[f][:3, 2] for f in frames], axis=0)
    up /= np.linalg.norm(up)
    origin = np.mean([truth.poses[f][:3, 3] for f in frames], axis=0)
    ground = origin - (origin @ up) * up
    ground /= np.linalg.norm(ground)
    shift = 0.05 * ground + 0.02 * np.cross(up, ground)
    poses = []
    for f in frames:
        T = truth.poses[f].copy()
        T[:3, 3] += shift
        poses.append({"frame": f, "T_cam_robot": T.tolist()})
    (tmp_path / "poses.json").write_text(json.dumps(poses))
    r = evaluate_poses(tmp_path, capture / "truth")
    assert r["axis_along_view_m"] == pytest.approx(0.05, abs=1e-3)
    assert r["axis_across_view_m"] == pytest.approx(0.02, abs=1e-3)
    errors = r["mask_errors"]
    assert errors["false_edge_pct"] > 0 and errors["false_off_edge_pct"] > 0
    assert errors["missed_edge_pct"] == errors["missed_off_edge_pct"] == 0.0


def test_eval_bad_inputs(capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "poses", str(tmp_path), str(capture / "truth"), "--json"]) == 2
    assert "run `nerfoot train --until masks`" in capsys.readouterr().err
    shutil.copytree(capture / "truth" / "masks", tmp_path / "masks")
    assert main(["eval", "poses", str(tmp_path), str(capture / "truth")]) == 2
    assert "poses.json: file is missing" in capsys.readouterr().err
    (tmp_path / "poses.json").write_text(
        json.dumps([{"frame": 0, "T_cam_robot": [[1, 0], [0, 1]]}])
    )
    with pytest.raises(InputError, match=r"\[0\].T_cam_robot"):
        evaluate_poses(tmp_path, capture / "truth")


def test_poses_stage_needs_every_mask(capture: Path, tmp_path: Path) -> None:
    (tmp_path / "masks").mkdir()
    stage = PosesStage()
    ctx = StageContext(
        capture=load_capture(capture),
        work=tmp_path,
        profile="quick",
        settings=stage.settings("quick"),
        log=logging.getLogger("test"),
        progress=Progress("poses", enabled=False),
        scratch=tmp_path / "scratch",
    )
    with pytest.raises(InputError, match=r"000000\.png: mask is missing"):
        stage.run(ctx)


SMALL = PosesStage.profiles["quick"].model_copy(
    update={
        "views": 12,
        "refine_iters": 12,
        "photometric": NerfSettings(
            density_res=32,
            feature_res=16,
            iterations=150,
            batch_rays=512,
            hull_views=12,
            test_pose_iterations=10,
            holdout_every=0,
            eval_frames=0,
        ),
    }
)
"""Stage poses' quick profile cut to a test's size: a 32-voxel field trained 150 steps."""


@pytest.mark.slow
@pytest.mark.cpu  # pure CPU, times nothing: beside the main suite
def test_fallback_runs_when_sfm_cannot_register(
    capture: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A plain-coloured robot at 320x240 has too few features: the fallback says so."""
    monkeypatch.setattr(PosesStage, "profiles", {"quick": SMALL, "full": SMALL})
    summary = run_pipeline(capture, tmp_path, until="poses")
    poses = summary.stages[1]
    assert poses.metrics["path"] == "fallback"
    assert any("fallback: too few features on the robot" in n for n in poses.notes)
    # 150 steps of a 32-voxel field touch nowhere near the silhouettes' floor: not trusted.
    assert any("floor from the silhouettes" in n for n in poses.notes), poses.notes
    assert poses.metrics["photometric_iterations"] == 150
    # Where the floor normal came from is said, and held only where the lines pin it.
    lines = [n for n in poses.notes if "floor normal from the scene's lines" in n]
    assert lines or any("floor normal from the images alone" in n for n in poses.notes)
    assert bool(lines) == (poses.metrics.get("scene_floor_pinned", 0) > 0)
    if poses.metrics.get("scene_floor_pinned") == 2:  # the lines hold the tilt: no ring
        assert poses.metrics["photometric_mask_band_px"] == 0
    assert "fallback" in (tmp_path / "train.log").read_text()
    r = evaluate_poses(tmp_path, capture / "truth")
    assert r["posed"] == 36
    assert r["spin_angle_rms_deg"] < 10.0 and r["camera_tilt_error_deg"] < 10.0
    # nerfstudio's parser: fl_x.. at the top, per frame file_path/transform_matrix/mask_path.
    meta = json.loads((tmp_path / "transforms.json").read_text())
    assert {"fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2"} <= meta.keys()
    assert meta["camera_model"] == "OPENCV" and len(meta["frames"]) == 36
    for frame in meta["frames"]:
        assert (tmp_path / frame["file_path"]).is_file()
        assert (tmp_path / frame["mask_path"]).is_file()
        assert np.asarray(frame["transform_matrix"]).shape == (4, 4)
    cap = load_capture(capture)
    assert meta["cx"] == pytest.approx(cap.camera.cx + 0.5)
    rebuilt = transforms(cap, _model_from(tmp_path), "{:06d}.png", "images")
    np.testing.assert_allclose(
        rebuilt["frames"][3]["transform_matrix"], meta["frames"][3]["transform_matrix"], atol=1e-9
    )


@pytest.mark.slow
@pytest.mark.cpu  # pure CPU, times nothing: beside the main suite
def test_poses_come_from_sfm_on_a_painted_robot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A robot with features enough registers in COLMAP, and the circle through its cameras
    gives the poses: the path a textured real robot takes."""
    capture = painted_capture(tmp_path)
    monkeypatch.setattr(PosesStage, "profiles", {"quick": SMALL, "full": SMALL})
    poses = run_pipeline(capture, tmp_path / "work", until="poses").stages[1]
    assert poses.metrics["path"] == "sfm", poses.notes
    assert poses.metrics["sfm_registered"] >= 36
    assert any(n.startswith("poses from SfM") for n in poses.notes)
    r = evaluate_poses(tmp_path / "work", capture / "truth")
    assert r["posed"] == 40
    assert r["spin_angle_rms_deg"] < 1.0 and r["camera_tilt_error_deg"] < 1.0
    assert r["axis_error_m"] < 0.03


def _model_from(work: Path) -> SpinModel:
    """The spin model behind a work folder's poses.json (for the export round trip)."""
    poses = {
        p["frame"]: np.asarray(p["T_cam_robot"])
        for p in json.loads((work / "poses.json").read_text())
    }
    frames = sorted(poses)
    return spin_model_of(np.stack([poses[f] for f in frames]), frames)
