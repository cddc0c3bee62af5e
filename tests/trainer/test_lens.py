"""`nerfoot lens calibrate`: the simulator's distorted lens recovered from chessboard views
(an image folder and a video), recordings that cannot fix a lens refused with the reason,
and the field-of-view fallback."""

from __future__ import annotations

import json
import logging
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.formats.camera_file import load_camera_json
from nerfoot.geometry import Camera
from nerfoot.geometry.board import ChessBoard
from nerfoot.sim.capture import Placement
from nerfoot.sim.chessboard import ChessboardViews, generate_chessboard
from trainer.capture.compare import camera_gap
from trainer.capture.lens import MIN_VIEWS

pytestmark = pytest.mark.cpu

BOARD = ["--board", "9x6", "--square-mm", "30"]


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 views of a 9x6 board through the sim world's distorted camera (cam2, 640x480)."""
    out = tmp_path_factory.mktemp("lens") / "board"
    assert main(["-q", "sim", "chessboard", "--out", str(out), "--camera", "cam2"]) == 0
    return out


def _calibrate(
    source: Path, out: Path, capsys: pytest.CaptureFixture[str], board: list[str] = BOARD
) -> tuple[int, dict[str, object]]:
    """`lens calibrate SOURCE --json`: its exit status and its JSON (its one line on stderr
    checked to say the same where it refuses)."""
    status = main(["-q", "lens", "calibrate", str(source), *board, "--out", str(out), "--json"])
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    if status == 1:
        assert captured.err.strip() == f"nerfoot: refused: {result['reason']}"
    return status, result


def _assert_recovers(estimate: Camera, truth: Camera) -> None:
    assert estimate.fx == pytest.approx(truth.fx, rel=0.01)
    assert estimate.fy == pytest.approx(truth.fy, rel=0.01)
    assert abs(estimate.cx - truth.cx) < 2.0 and abs(estimate.cy - truth.cy) < 2.0
    gap = camera_gap(estimate, truth)  # the truth's rays through the estimate, over the image
    assert gap["median_px"] < 0.5 and gap["p95_px"] < 1.0, gap


@pytest.mark.parametrize("source", ["images", "video.mp4"])
def test_calibrates_the_simulated_lens(
    views: Path, source: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out = _calibrate(views / source, tmp_path / "camera.json", capsys)
    assert status == 0 and out["ok"] is True
    report = out["calibration"]
    assert isinstance(report, dict)
    assert report["views"] >= 18 and report["rms_px"] < 0.2 and report["coverage"] > 0.8
    assert len(report["per_view_rms_px"]) == report["views"]
    estimate = load_camera_json(tmp_path / "camera.json")
    assert estimate.model == "opencv"
    _assert_recovers(estimate, load_camera_json(views / "truth" / "camera.json"))


def _folder(tmp_path: Path, images: list[Path]) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, image in enumerate(images):
        shutil.copy(image, folder / f"{i:04d}.png")
    return folder


def test_refuses_too_few_views(
    views: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    few = _folder(tmp_path, sorted((views / "images").iterdir())[: MIN_VIEWS - 3])
    status, out = _calibrate(few, tmp_path / "camera.json", capsys)
    assert status == 1 and out["ok"] is False
    assert f"only {MIN_VIEWS - 3} distinct views of the whole board" in str(out["reason"])
    assert not (tmp_path / "camera.json").exists()


def test_refuses_one_pose_repeated(
    views: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    same = _folder(tmp_path, [views / "images" / "0003.png"] * 12)
    status, out = _calibrate(same, tmp_path / "camera.json", capsys)
    assert status == 1 and "only 1 distinct view of the whole board (12 of 12 frames" in str(
        out["reason"]
    )


def test_refuses_boards_all_fronto_parallel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat = tmp_path / "flat"
    generate_chessboard(
        flat,
        board=ChessBoard(9, 6, 0.03),
        count=12,
        seed=1,
        camera="cam2",
        views=ChessboardViews(max_tilt_deg=0.0),
    )
    status, out = _calibrate(flat / "images", tmp_path / "camera.json", capsys)
    assert status == 1 and "tilt varies by only" in str(out["reason"])


def test_refuses_boards_kept_from_the_edges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    middle = tmp_path / "middle"
    generate_chessboard(
        middle,
        board=ChessBoard(6, 4, 0.04),
        count=10,
        camera="cam2",
        placement=Placement(width=320, height=240),
        views=ChessboardViews(margin_px=40.0, width_fraction=(0.3, 0.45)),
    )
    board = ["--board", "6x4", "--square-mm", "40"]
    status, out = _calibrate(middle / "images", tmp_path / "camera.json", capsys, board)
    assert status == 1 and "the corners reach" in str(out["reason"])


def test_hfov_writes_the_centred_pinhole(
    views: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    out = tmp_path / "camera.json"
    with caplog.at_level(logging.WARNING):
        argv = ["lens", "calibrate", "--hfov", "80", "--size", "640x480", "--out", str(out)]
        assert main(argv) == 0
    assert "not a calibration" in caplog.text
    camera = load_camera_json(out)
    f = 320.0 / math.tan(math.radians(40.0))
    assert camera == Camera(640, 480, f, f, 319.5, 239.5)
    assert camera.model == "pinhole"
    capsys.readouterr()
    truth = views / "truth" / "camera.json"
    assert main(["lens", "compare", str(out), str(truth), "--json"]) == 0
    gap = json.loads(capsys.readouterr().out)
    assert gap["corners_px"] > gap["p95_px"] > gap["median_px"] > 0.0


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["src", "--board", "9by6", "--square-mm", "30"], "--board"),
        (["src", "--board", "1x6", "--square-mm", "30"], "--board"),
        (["src", "--square-mm", "30"], "--board"),
        (["src", "--board", "9x6", "--square-mm", "-3"], "--square-mm"),
        (["--hfov", "80"], "--size"),
        (["--hfov", "80", "--size", "0x480"], "--size"),
        (["--hfov", "180", "--size", "640x480"], "--hfov"),
        (["nowhere.mp4", "--board", "9x6", "--square-mm", "30"], "SOURCE"),
    ],
)
def test_bad_input_is_exit_2_naming_the_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str
) -> None:
    full = ["lens", "calibrate", *argv, "--out", str(tmp_path / "camera.json")]
    try:
        status = main(full)
    except SystemExit as exc:  # argparse's own refusal of a malformed value
        status = int(exc.code or 0)
    assert status == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "camera.json").exists()


def test_grid_gap_of_a_camera_with_itself_is_nil() -> None:
    camera = Camera(320, 240, 250.0, 250.0, 160.0, 120.0, (-0.1, 0.02, 0.0, 0.0, 0.0), "opencv")
    assert camera_gap(camera, camera)["max_px"] < 1e-9
    shifted = Camera(320, 240, 250.0, 250.0, 161.0, 120.0)
    gap = camera_gap(shifted, Camera(320, 240, 250.0, 250.0, 160.0, 120.0))
    assert np.isclose(gap["median_px"], 1.0) and np.isclose(gap["max_px"], 1.0)
