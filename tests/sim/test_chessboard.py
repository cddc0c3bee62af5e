"""Simulated chessboard views: the board where its pose puts it, through the world camera's
lens, wholly in the image, the same for the same seed."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.formats.camera_file import load_camera_json
from nerfoot.geometry.board import ChessBoard
from nerfoot.sim.chessboard import ChessboardViews, board_texture, render_view, sample_pose
from nerfoot.sim.config import load_world_config
from nerfoot.sim.lens import LensWarp
from nerfoot.sim.noise import SensorNoise
from nerfoot.sim.world import camera_from_spec
from trainer.capture.views import find_corners

pytestmark = pytest.mark.cpu

BOARD = ChessBoard(9, 6, 0.03)


def _views(out: Path, *extra: str) -> int:
    argv = ["-q", "sim", "chessboard", "--out", str(out), "--resolution", "320x240"]
    return main([*argv, "--count", "3", "--camera", "cam2", *extra])


def test_views_are_written_with_the_world_cameras_lens(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _views(tmp_path / "a", "--seed", "4", "--json") == 0
    assert json.loads(capsys.readouterr().out)["views"] == 3
    camera = load_camera_json(tmp_path / "a" / "truth" / "camera.json")
    assert (camera.width, camera.height, camera.dist) == (320, 240, (-0.12, 0.03, 0.0, 0.0, 0.0))
    images = sorted((tmp_path / "a" / "images").iterdir())
    assert [p.name for p in images] == ["0000.png", "0001.png", "0002.png"]
    video = cv2.VideoCapture(str(tmp_path / "a" / "video.mp4"))
    frames = 0
    while video.grab():
        frames += 1
    assert frames == 3 * ChessboardViews().frames_per_view
    assert _views(tmp_path / "b", "--seed", "4") == 0
    for name in ("0000.png", "0002.png"):
        first = (tmp_path / "a" / "images" / name).read_bytes()
        assert first == (tmp_path / "b" / "images" / name).read_bytes()


def test_the_board_is_where_its_pose_projects_it() -> None:
    """Corners found in a clean render lie within a fraction of a pixel of the board's
    corners projected through the distorted camera: the render is the camera model."""
    camera = camera_from_spec(load_world_config().camera("cam2"))[0]
    warp = LensWarp.for_camera(camera)
    rng = np.random.default_rng(0)
    texture = board_texture(BOARD)
    for _ in range(3):
        T = sample_pose(warp, BOARD, ChessboardViews(), rng)
        image = render_view(warp, BOARD, texture, T, rng)
        found = find_corners(SensorNoise(0.0, 0.0, 0.0).apply(image, rng), BOARD)
        assert found is not None
        truth = camera.project_from(T, BOARD.object_points())
        if np.linalg.norm(found[0] - truth[0]) > np.linalg.norm(found[-1] - truth[0]):
            found = found[::-1]  # a 9x6 board looks the same turned half round
        assert float(np.sqrt(np.mean(np.sum((found - truth) ** 2, axis=1)))) < 0.15
        paper = camera.project_from(T, np.array([[x, y, 0.0] for x, y in _corners()]))
        assert np.all(paper >= 0) and np.all(paper <= [camera.width - 1, camera.height - 1])


def _corners() -> list[tuple[float, float]]:
    x0, y0, x1, y1 = BOARD.paper()
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def test_bad_options_are_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _views(tmp_path / "c", "--max-tilt", "80") == 2
    assert "--max-tilt" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        _views(tmp_path / "c", "--board", "9")
    assert exc.value.code == 2
    assert "--board" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
