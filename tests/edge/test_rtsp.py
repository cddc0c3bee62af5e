"""The OpenCV camera source on a real RTSP server (GStreamer's, `rtsp_server.py`) serving
H.264: frames arrive, the server's restart is a stop while it is gone, then a reconnect
with backoff, and frames again."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from edge_runtime.sources.base import create_source
from edge_runtime.sources.reader import CameraReader
from nerfoot.net import free_port
from tests.edge.harness import camera_config, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

SYSTEM_PYTHON = Path("/usr/bin/python3")
SERVER = Path(__file__).with_name("rtsp_server.py")


def _has_gstreamer() -> bool:
    """Debian's GObject bindings, RTSP server and x264 encoder (`make rtsp-server`)."""
    if not SYSTEM_PYTHON.exists():
        return False
    probe = (
        "import gi; gi.require_version('Gst', '1.0'); gi.require_version('GstRtspServer', '1.0');"
        "from gi.repository import Gst, GstRtspServer; Gst.init(None);"
        "assert Gst.ElementFactory.find('x264enc') and Gst.ElementFactory.find('rtph264pay')"
    )
    done = subprocess.run([SYSTEM_PYTHON, "-c", probe], check=False, capture_output=True)
    return done.returncode == 0


needs_gstreamer = pytest.mark.skipif(
    not _has_gstreamer(), reason="GStreamer's RTSP server is not installed (make rtsp-server)"
)


class RtspServer:
    """The server as its own process, started and stopped like a camera going away."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> str:
        self.proc = subprocess.Popen(
            [SYSTEM_PYTHON, SERVER, "--port", str(self.port), "--path", "/cam", "--fps", "15"],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.startswith("ready "), line
        return line.split()[1]

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
            self.proc = None


@pytest.fixture
def server() -> Iterator[RtspServer]:
    s = RtspServer(free_port())
    try:
        yield s
    finally:
        s.stop()


@needs_gstreamer
def test_rtsp_h264_stream_survives_the_server_restarting(server: RtspServer) -> None:
    url = server.start()
    cfg = camera_config(
        url, read_timeout_s=1.0, open_timeout_s=2.0, backoff_min_s=0.2, backoff_max_s=1.0
    )
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        wait(lambda: reader.counters.frames >= 5, timeout=20)
        frame = reader.take()
        assert frame is not None and frame.image.shape == (480, 640, 3)
        assert reader.connected and reader.source.live
        server.stop()  # the camera goes away
        wait(lambda: not reader.connected, timeout=10)
        gone = reader.counters.frames
        time.sleep(0.5)
        assert reader.counters.frames == gone  # nothing arrives while it is gone
        server.start()  # and comes back on the same address
        wait(lambda: reader.counters.frames > gone + 5, timeout=30)
        assert reader.connected and reader.counters.reconnects >= 1
        assert reader.counters.errors >= 1
        assert reader.take() is not None
    finally:
        reader.stop()
