"""`nerfoot edge run` as a process: a video file through OpenCV, the bundle in onnxruntime,
commands over zenoh on 127.0.0.1 to the drivers' Receiver, HTTP status/metrics/live view,
and SIGTERM sending a stop before the process exits."""

from __future__ import annotations

import shutil
import signal
import subprocess
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import edge_process, http_json, link_options, receiver, wait, write_toml

pytestmark = [pytest.mark.gateway, pytest.mark.slow]


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=5) as r:
        data: bytes = r.read()
        return data


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.process
def test_daemon_process(
    tmp_path: Path,
    scene: SyntheticScene,
    key_file: Path,
    make_config: Callable[..., dict[str, Any]],
) -> None:
    video = tmp_path / "hall.avi"
    scene.write_video(str(video), [Pose2D(0.8 + 0.01 * i, 0.0, 0.0) for i in range(30)], fps=15)
    port, http = free_port(), free_port()
    raw = make_config(str(video), http__port=http)
    raw["cameras"]["cam0"]["loop"] = True
    raw["robots"]["r1"]["options"] = link_options(port)
    cfg = write_toml(tmp_path / "edge.toml", raw)
    base = f"http://127.0.0.1:{http}"
    with receiver("r1", key_file, port) as robot, edge_process(cfg) as edge:
        wait(lambda: robot.driving(0.0), timeout=20, what="velocity commands")
        status = http_json(http)
        assert status["ready"] and status["bundle"]["ok"]
        assert status["cameras"]["cam0"]["frames"] > 0
        assert status["robots"]["r1"]["tracked"] and status["robots"]["r1"]["link_connected"]
        metrics = _get(f"{base}/metrics").decode()
        assert 'nerfoot_edge_stage_seconds_bucket{le="0.005",stage="inference"}' in metrics
        assert "nerfoot_edge_camera_frames_total" in metrics
        assert _get(f"{base}/live/cam0/frame.jpg")[:2] == b"\xff\xd8"
        t_term = time.monotonic()
        edge.proc.send_signal(signal.SIGTERM)
        assert edge.proc.wait(timeout=15) == 0
        assert robot.first({"stop"}, t_term) is not None
        assert not robot.driving(robot.first({"stop"}, t_term).t + 0.01)
    assert "STOP (shutdown)" in edge.stderr


@pytest.mark.skipif(_chromium() is None, reason="chromium is not installed")
def test_live_view_in_headless_chromium(
    scene: SyntheticScene, make_config: Callable[..., dict[str, Any]]
) -> None:
    from edge_runtime.daemon import EdgeDaemon
    from edge_runtime.daemon_thread import DaemonThread
    from edge_runtime.synthetic.world import SyntheticWorld
    from tests.edge.harness import config

    world = SyntheticWorld({"cam0": scene}, {"r1": Pose2D(1.0, 0.2, 0.5)})
    raw = make_config("cam0")
    raw["cameras"]["cam0"]["kind"] = "synthetic"
    raw["robots"]["r1"]["options"] = link_options(free_port())  # nobody listens: fine
    daemon = EdgeDaemon(config(raw), context={"world": world})
    with DaemonThread(daemon, http=True):
        wait(lambda: daemon.http_port and daemon.pipelines["cam0"].latest, what="a frame")
        url = f"http://127.0.0.1:{daemon.http_port}/live/cam0"
        args = [
            str(_chromium()),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=3000",
        ]
        dom = subprocess.run(
            [*args, "--dump-dom", url], capture_output=True, text=True, timeout=90, check=False
        )
        assert 'data-frame="640x480"' in dom.stdout, dom.stderr[-2000:]
