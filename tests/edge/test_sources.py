"""Camera readers on real files through OpenCV: newest frame only, counters, reconnects."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import pytest

from edge_runtime.config import CameraConfig, FloorConfig
from edge_runtime.sources.base import create_source
from edge_runtime.sources.reader import CameraReader
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D

pytestmark = pytest.mark.gateway

FLOOR = FloorConfig(polygons=[[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]])


def _camera(source: str, **kw: object) -> CameraConfig:
    return CameraConfig(
        source=source,
        calibration="cam0",
        floor=FLOOR,
        robots=["r1"],
        **kw,  # type: ignore[arg-type]
    )


def _wait(pred: object, timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():  # type: ignore[operator]
            return
        time.sleep(0.01)
    raise AssertionError("timed out")


def test_video_file_newest_frame_and_drops(tmp_path: Path, scene: SyntheticScene) -> None:
    video = tmp_path / "walk.avi"
    poses = [Pose2D(0.5 + 0.05 * i, 0.0, 0.0) for i in range(20)]
    scene.write_video(str(video), poses, fps=30)
    reader = CameraReader("cam0", create_source(_camera(str(video), fps=60.0)))
    reader.start()
    try:
        _wait(lambda: reader.finished)
    finally:
        reader.stop()
    c = reader.counters
    assert c.frames == 20
    assert c.drops == 19  # nobody took them: each new frame replaced the previous one
    frame = reader.take()
    assert frame is not None and frame.seq == 19 and frame.image.shape == (480, 640, 3)
    assert reader.take() is None


def test_folder_source_loops(tmp_path: Path, scene: SyntheticScene) -> None:
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i:04d}.png"), scene.render([Pose2D(1.0, 0.0, 0.0)]))
    cfg = _camera(str(tmp_path), kind="folder", fps=100.0, loop=True)
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        _wait(lambda: reader.counters.frames >= 7)
    finally:
        reader.stop()
    assert reader.counters.reconnects >= 2  # a looped source is reopened at its end


def test_missing_source_retries_with_backoff(tmp_path: Path) -> None:
    cfg = _camera(str(tmp_path / "none.avi"), backoff_min_s=0.05, backoff_max_s=0.1)
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        _wait(lambda: reader.counters.errors >= 3)
        assert not reader.connected
    finally:
        reader.stop()


def test_stall_is_detected_once(tmp_path: Path, scene: SyntheticScene) -> None:
    video = tmp_path / "short.avi"
    scene.write_video(str(video), [Pose2D(1.0, 0.0, 0.0)] * 3, fps=30)
    reader = CameraReader("cam0", create_source(_camera(str(video), stall_s=0.1, fps=30.0)))
    now = time.monotonic()
    assert reader.check_stall(now + 1.0)
    assert reader.check_stall(now + 1.1)
    assert reader.counters.stalls == 1
