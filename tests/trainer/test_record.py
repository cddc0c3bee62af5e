"""`nerfoot record` as a real process: from a video file, from a real RTSP server
(GStreamer's, tests/edge/rtsp_server.py) serving a simulated spin, and from its live test
pattern stopped by SIGINT with the MJPEG preview watched meanwhile."""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from nerfoot.formats.camera_file import write_camera_json
from nerfoot.formats.capture import load_capture
from nerfoot.net import free_port
from nerfoot.sim.capture import Placement, generate_capture
from tests.edge.test_rtsp import SERVER, SYSTEM_PYTHON, needs_gstreamer
from trainer.capture.timing import DROP_GAP_RATIO, Reading, frame_times, gaps

REPO = Path(__file__).resolve().parents[2]
FPS = 10
FRAMES = 40


@pytest.fixture(scope="module")
def spin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated spin (40 frames of 320x240 at 10 fps) and its video as MJPEG AVI,
    which Debian's GStreamer plugins decode for the RTSP server."""
    root = tmp_path_factory.mktemp("spin")
    generate_capture(
        root / "sim", frames=FRAMES, spins=1.0, seed=2, placement=Placement(width=320, height=240)
    )
    cap = load_capture(root / "sim")
    writer = cv2.VideoWriter(
        str(root / "clip.avi"), cv2.VideoWriter.fourcc(*"MJPG"), FPS, (320, 240)
    )
    for _, img in cap.read_frames():
        writer.write(img)
    writer.release()
    return root


def _nerfoot(*args: str) -> list[str]:
    return [sys.executable, "-m", "nerfoot.cli", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        _nerfoot(*args), capture_output=True, text=True, env=_env(), timeout=120, check=False
    )


def _check_capture(out: Path, fps: float, *, robot: bool = True) -> None:
    """A valid capture: frames, timestamps, fps, scale; a spinning `robot`'s boxes found (a
    test pattern's ball gets boxes too, but no promise on how many)."""
    stamps = (out / "timestamps.csv").read_text().splitlines()
    assert stamps[0] == "frame,t_s"
    times = [float(line.split(",")[1]) for line in stamps[1:]]
    assert times[0] == 0.0 and all(b > a for a, b in itertools.pairwise(times))
    cap = load_capture(out)
    assert len(cap.boxes) >= (0.8 * cap.frame_count if robot else 1)
    assert json.loads((out / "boxes.json").read_text())["frames_boxed"] == len(cap.boxes)
    assert cap.frame_count == len(times)
    assert cap.fps == pytest.approx(fps, rel=0.05)
    assert cap.camera_height_m == 2.5 and cap.robot_length_m is None
    assert (cap.camera.width, cap.camera.height) == (320, 240)


def test_record_from_a_video_file(spin: Path, tmp_path: Path) -> None:
    write_camera_json(tmp_path / "camera.json", load_capture(spin / "sim").camera)
    out = tmp_path / "cap"
    done = _run(
        "record", str(spin / "clip.avi"), "--out", str(out), "--seconds", "2",
        "--camera-height", "2.5", "--camera", str(tmp_path / "camera.json"), "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["clock"] == "stream" and summary["stopped"] == "seconds"
    assert summary["duplicates"] == 0 and summary["drops"] == 0
    assert summary["seconds"] == pytest.approx(2.0, abs=0.11)
    assert summary["next"] == f"nerfoot check-capture {out}" and summary["boxes"] > 0
    _check_capture(out, FPS)
    assert load_capture(out).camera == load_capture(spin / "sim").camera
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".cap.")]  # no temporaries


def test_record_refuses_a_bad_source_and_a_bad_camera_file(spin: Path, tmp_path: Path) -> None:
    done = _run(
        "record", str(tmp_path / "none.avi"), "--out", str(tmp_path / "a"), "--seconds", "1",
        "--robot-length", "0.9", "--hfov", "60",
    )  # fmt: skip
    assert done.returncode == 2 and "none.avi" in done.stderr and "SOURCE" in done.stderr
    (tmp_path / "camera.json").write_text(
        json.dumps({"format": "nerfoot-camera/1", "camera": {"model": "pinhole"}})
    )
    done = _run(
        "record", str(spin / "clip.avi"), "--out", str(tmp_path / "b"), "--seconds", "1",
        "--robot-length", "0.9", "--camera", str(tmp_path / "camera.json"),
    )  # fmt: skip
    assert done.returncode == 2 and "camera.json: camera.width" in done.stderr
    assert not (tmp_path / "b").exists()


def test_drops_are_gaps_over_the_ratio_of_the_median_interval() -> None:
    times = [0.0, 0.1, 0.2, 0.3, 0.6, 0.7, 0.7 + 0.1 * DROP_GAP_RATIO * 0.99]
    lost = gaps(times)
    assert (lost.drops, lost.missing_frames) == (1, 2)
    assert lost.longest_gap_s == pytest.approx(0.3)
    # an RTSP stream's first frames have no timestamp: put back at the median interval
    clock, t = frame_times([Reading(0.0, 5.0), Reading(0.0, 5.0), *(
        Reading(100.0 * k, 5.0) for k in range(1, 5))])  # fmt: skip
    assert clock == "stream" and t == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    clock, t = frame_times([Reading(None, 1.0), Reading(None, 1.5)])
    assert clock == "arrival" and t == [0.0, 0.5]


class _Server:
    """tests/edge/rtsp_server.py as a process; its URL once it listens."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [SYSTEM_PYTHON, SERVER, "--port", str(free_port()), *args],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.startswith("ready "), line
        self.url = line.split()[1]

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)


@pytest.fixture
def served_spin(spin: Path) -> Iterator[str]:
    server = _Server("--file", str(spin / "clip.avi"), "--fps", str(FPS))
    try:
        yield server.url
    finally:
        server.stop()


@pytest.mark.slow
@needs_gstreamer
def test_record_an_rtsp_stream_of_a_spin(served_spin: str, spin: Path, tmp_path: Path) -> None:
    out = tmp_path / "cap"
    done = _run(
        "record", served_spin, "--out", str(out), "--seconds", "3",
        "--camera-height", "2.5", "--hfov", "60", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["clock"] == "stream" and summary["stopped"] == "seconds"
    assert summary["drops"] == 0 and summary["duplicates"] <= 1
    assert summary["frames"] >= 3 * FPS - 1
    assert "pinhole guessed from --hfov" in done.stderr
    _check_capture(out, FPS)


def _one_jpeg_part(port: int, timeout_s: float = 30.0) -> bytes:
    """The first JPEG of the preview's multipart/x-mixed-replace stream."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
            break
        except ConnectionRefusedError:
            assert time.monotonic() < deadline, "the preview never listened"
            time.sleep(0.1)
    with sock:
        sock.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        data = b""
        while b"\xff\xd9" not in data[data.find(b"\xff\xd8") :] or b"\xff\xd8" not in data:
            chunk = sock.recv(65536)
            assert chunk, "the preview closed before a whole JPEG"
            data += chunk
    assert b"multipart/x-mixed-replace" in data and b"Content-Type: image/jpeg" in data
    start = data.find(b"\xff\xd8")
    return data[start : data.find(b"\xff\xd9", start) + 2]


@pytest.mark.slow
@needs_gstreamer
def test_sigint_keeps_a_valid_capture_and_the_preview_serves_jpegs(
    spin: Path, tmp_path: Path
) -> None:
    server = _Server("--size", "320x240", "--fps", str(FPS))
    out, port = tmp_path / "cap", free_port()
    args = [
        "record", server.url, "--out", str(out), "--seconds", "60",
        "--camera-height", "2.5", "--hfov", "60", "--preview", str(port), "--json",
    ]  # fmt: skip
    proc = subprocess.Popen(
        _nerfoot(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        jpeg = _one_jpeg_part(port)
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None and image.shape == (240, 320, 3)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        server.stop()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["stopped"] == "signal" and summary["frames"] >= 5
    _check_capture(out, FPS, robot=False)
