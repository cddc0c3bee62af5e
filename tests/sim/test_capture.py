"""Simulated captures and evaluation sets: valid, true to their truth, realistic, deterministic."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Polygon

from nerfoot.cli import main
from nerfoot.formats.capture import load_capture, load_truth
from nerfoot.formats.evalset import load_evalset
from nerfoot.geometry import Footprint, Pose2D, invert
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.sim.capture import Placement, generate_capture
from nerfoot.sim.evalset import generate_evalset
from nerfoot.sim.world import SimWorld

SMALL = Placement(width=320, height=240)


def _coverage(folder: Path) -> list[float]:
    """Per frame: the share of the projected truth footprint under the truth silhouette."""
    cap, truth = load_capture(folder), load_truth(folder)
    out = []
    for frame, T_cam_robot in sorted(truth.poses.items()):
        fp = footprint_mask(truth.footprint, Pose2D(0, 0, 0), cap.camera, T_cam_robot) > 0
        out.append(float((fp & (truth.mask(frame) > 0)).sum() / fp.sum()))
    return out


@pytest.fixture(scope="module")
def box_capture(box_urdf: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cap") / "box"
    generate_capture(out, robot=str(box_urdf), frames=40, spins=1.0, seed=3, placement=SMALL)
    return out


def test_capture_is_valid_and_true(box_capture: Path) -> None:
    cap, truth = load_capture(box_capture), load_truth(box_capture)
    assert cap.frame_count == 40 and (cap.camera.width, cap.camera.height) == (320, 240)
    assert cap.camera_height_m == pytest.approx(2.5)
    assert 0 <= (cap.facing_camera_frame or 0) < 40
    assert min(_coverage(box_capture)) > 0.93
    # Boxes hug the silhouette within the detector's few pixels.
    for frame, box in cap.boxes.items():
        ys, xs = np.nonzero(truth.mask(frame))
        assert abs(box.x1 - xs.min()) < 8 and abs(box.y2 - ys.max()) < 8
    assert truth.T_cam_floor is not None
    poses = json.loads((box_capture / "truth" / "poses.json").read_text())
    T_floor_robot0 = np.asarray(poses[0]["T_floor_robot"])
    np.testing.assert_allclose(
        truth.poses[0] @ invert(T_floor_robot0), truth.T_cam_floor, atol=1e-9
    )


def test_spin_is_like_a_real_calibration(box_capture: Path) -> None:
    truth = load_truth(box_capture)
    yaw = np.array([truth.yaw[i] for i in sorted(truth.yaw)])
    assert yaw[0] == 0.0
    steps = np.diff(yaw)
    assert np.all(np.sign(steps) == np.sign(steps[0]))  # one direction
    assert abs(yaw[-1] + steps.mean()) == pytest.approx(2 * np.pi, rel=0.05)  # one turn
    assert steps.std() / abs(steps.mean()) > 0.05  # not a constant rate
    poses = json.loads((box_capture / "truth" / "poses.json").read_text())
    centre = np.array([np.asarray(p["T_floor_robot"])[:2, 3] for p in poses])
    wander = np.linalg.norm(centre, axis=1)
    assert 0.0005 < wander.max() < 0.006  # a few millimetres


@pytest.fixture(scope="module")
def husky_capture(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    """The issue's capture, `sim capture --robot husky --seed 1`, and how long it took (s)."""
    out = tmp_path_factory.mktemp("husky") / "c"
    started = time.perf_counter()
    assert main(["sim", "capture", "--robot", "husky", "--out", str(out), "--seed", "1"]) == 0
    return out, time.perf_counter() - started


@pytest.mark.slow
def test_husky_capture_truth_under_silhouette(husky_capture: tuple[Path, float]) -> None:
    out, _ = husky_capture
    coverage = _coverage(out)
    # Round wheels and bumpers overhang the floor outline: part of it is visible floor.
    assert min(coverage) > 0.6 and float(np.mean(coverage)) > 0.7
    fp = load_truth(out).footprint
    assert fp.area == pytest.approx(0.612, abs=0.01)


def _digest(folder: Path) -> dict[str, str]:
    files = ["boxes.csv", "capture.json", "truth/poses.json", "truth/footprint.json"]
    files += [f"truth/masks/{p.name}" for p in sorted((folder / "truth" / "masks").iterdir())]
    out = {f: hashlib.sha256((folder / f).read_bytes()).hexdigest() for f in files}
    frames = load_capture(folder).load_frames()
    out["frames"] = hashlib.sha256(frames.tobytes()).hexdigest()
    return out


def test_deterministic_for_a_seed(box_urdf: Path, tmp_path: Path) -> None:
    small = Placement(width=160, height=120)
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        generate_capture(
            tmp_path / name, robot=str(box_urdf), frames=10, seed=seed, placement=small
        )
    a, b, c = (_digest(tmp_path / n) for n in "abc")
    assert a == b
    assert a["truth/poses.json"] != c["truth/poses.json"] and a["frames"] != c["frames"]


def test_camera_placement_and_distortion(box_urdf: Path, tmp_path: Path) -> None:
    placement = Placement(
        distance_m=2.0,
        height_m=1.8,
        azimuth_deg=-90,
        width=320,
        height=240,
        dist=(-0.2, 0.05, 0, 0, 0),
    )
    generate_capture(tmp_path / "d", robot=str(box_urdf), frames=6, seed=0, placement=placement)
    cap, truth = load_capture(tmp_path / "d"), load_truth(tmp_path / "d")
    assert cap.camera.model == "opencv" and cap.camera.dist[0] == -0.2
    cam_pos = invert(truth.T_cam_world)[:3, 3]
    np.testing.assert_allclose(cam_pos, [0.0, -2.0, 1.8], atol=1e-9)
    assert min(_coverage(tmp_path / "d")) > 0.93


def test_frames_folder_when_no_mp4_codec(
    box_urdf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class NoCodec:
        fourcc = staticmethod(cv2.VideoWriter.fourcc)

        def __init__(self, *args: object) -> None:
            pass

        def isOpened(self) -> bool:
            return False

        def release(self) -> None:
            pass

    monkeypatch.setattr(cv2, "VideoWriter", NoCodec)
    generate_capture(
        tmp_path / "f", robot=str(box_urdf), frames=3, placement=Placement(width=160, height=120)
    )
    cap = load_capture(tmp_path / "f")
    assert cap.video is None and cap.frames_pattern == "frames/%06d.jpg"
    assert cap.frame_count == 3 and cap.load_frames().shape == (3, 120, 160, 3)


def test_cli_bad_input_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "capture", "--robot", "roomba", "--out", str(tmp_path / "x")]) == 2
    assert "--robot" in capsys.readouterr().err
    missing = tmp_path / "none.urdf"
    assert main(["sim", "capture", "--robot", str(missing), "--out", str(tmp_path / "x")]) == 2
    assert "none.urdf: --robot: URDF file is missing" in capsys.readouterr().err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    assert main(["sim", "capture", "--out", str(tmp_path / "mine")]) == 2
    assert "is not an earlier output" in capsys.readouterr().err
    assert main(["sim", "evalset", "--out", str(tmp_path / "mine"), "--count", "1"]) == 2
    assert "mine: --out: exists and is not an earlier output" in capsys.readouterr().err
    assert (tmp_path / "mine" / "thesis.tex").exists()
    out = ["--out", str(tmp_path / "y")]
    assert main(["sim", "capture", *out, "--resolution", "0x10"]) == 2
    assert "--resolution: Input should be greater than 0" in capsys.readouterr().err
    assert main(["sim", "capture", *out, "--fov", "500"]) == 2
    assert "--fov: Input should be less than 170" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:  # argparse: usage and the reason, exit 2
        main(["sim", "evalset", *out, "--seed", "-1"])
    assert exited.value.code == 2 and "argument --seed: must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_json_stdout_is_clean(
    box_urdf: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """pybullet prints URDF warnings from C; --json stdout must hold only the JSON object."""
    args = ["sim", "capture", "--robot", str(box_urdf), "--out", str(tmp_path / "j")]
    assert main([*args, "--frames", "2", "--resolution", "160x120", "--json"]) == 0
    out = capfd.readouterr().out
    assert json.loads(out)["frames"] == 2


def test_evalset_masks_are_the_projected_footprint(box_urdf: Path, tmp_path: Path) -> None:
    generate_evalset(tmp_path / "ev", robot=str(box_urdf), count=4, seed=2)
    ev = load_evalset(tmp_path / "ev")
    assert len(ev) == 4
    footprint = Footprint.from_json(ev.meta["robot"]["footprint_m"])
    with SimWorld.load(None) as world:
        free = world.free_space()
    for item, image, mask in ev:
        pose = Pose2D(item.x, item.y, item.yaw_rad)
        np.testing.assert_array_equal(
            mask, footprint_mask(footprint, pose, ev.camera, ev.T_cam_world)
        )
        assert free.contains(Polygon(footprint.at(pose)))
        assert image.shape == (ev.camera.height, ev.camera.width, 3)
        assert (mask > 0).sum() > 100


def test_evalset_occluders_hide_the_robot_not_its_label(box_urdf: Path, tmp_path: Path) -> None:
    generate_evalset(tmp_path / "plain", robot=str(box_urdf), count=6, seed=2)
    generate_evalset(tmp_path / "occ", robot=str(box_urdf), count=6, seed=2, occluders=2)
    plain, occ = load_evalset(tmp_path / "plain"), load_evalset(tmp_path / "occ")
    visible = [item.extra["visible_fraction"] for item in occ.items]
    assert all(0.0 <= v <= 1.0 for v in visible) and min(visible) < 0.9  # someone in front
    assert max(visible) == 1.0  # and images with nobody
    assert "visible_fraction" not in plain.items[0].extra
    for (a, _, mask_a), (b, _, mask_b) in zip(plain, occ, strict=True):
        assert (a.x, a.y, a.yaw_rad) == (b.x, b.y, b.yaw_rad)  # the same draws as without
        np.testing.assert_array_equal(mask_a, mask_b)  # the whole footprint, hidden or not


@pytest.mark.slow
def test_full_capture_under_a_minute(husky_capture: tuple[Path, float]) -> None:
    out, seconds = husky_capture
    cap = load_capture(out)
    assert cap.frame_count == 150 and (cap.camera.width, cap.camera.height) == (640, 480)
    assert 130 <= len(cap.boxes) < 150  # a few detections are missing
    assert cap.video is not None and cap.video.name == "video.mp4"
    print(f"150-frame 640x480 capture: {seconds:.1f} s")
    assert seconds < 60
