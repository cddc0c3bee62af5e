"""Camera readers on real files through OpenCV: newest frame only, counters, reconnects."""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from aiohttp import web

from edge_runtime.config import CameraConfig, FloorConfig
from edge_runtime.sources.base import create_source
from edge_runtime.sources.reader import CameraReader
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D
from tests.edge.harness import wait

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


def test_video_file_newest_frame_and_drops(tmp_path: Path, scene: SyntheticScene) -> None:
    video = tmp_path / "walk.avi"
    poses = [Pose2D(0.5 + 0.05 * i, 0.0, 0.0) for i in range(20)]
    scene.write_video(str(video), poses, fps=30)
    reader = CameraReader("cam0", create_source(_camera(str(video), fps=60.0)))
    reader.start()
    try:
        wait(lambda: reader.finished)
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
        wait(lambda: reader.counters.frames >= 7)
    finally:
        reader.stop()
    assert reader.counters.reconnects >= 2  # a looped source is reopened at its end


def test_missing_source_retries_with_backoff(tmp_path: Path) -> None:
    cfg = _camera(str(tmp_path / "none.avi"), backoff_min_s=0.05, backoff_max_s=0.1)
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        wait(lambda: reader.counters.errors >= 3)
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


class _MjpegServer:
    """An HTTP MJPEG stream (what IP cameras serve) on 127.0.0.1, that can go away."""

    def __init__(self, image: npt.NDArray[np.uint8]) -> None:
        ok, buf = cv2.imencode(".jpg", image)
        assert ok
        self.jpeg = buf.tobytes()
        self.loop = asyncio.new_event_loop()
        self.runner: web.AppRunner | None = None
        threading.Thread(target=self.loop.run_forever, daemon=True).start()

    async def _stream(self, request: web.Request) -> web.StreamResponse:
        r = web.StreamResponse(
            headers={"Content-Type": "multipart/x-mixed-replace; boundary=frame"}
        )
        await r.prepare(request)
        head = f"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {len(self.jpeg)}\r\n\r\n"
        while True:
            await r.write(head.encode() + self.jpeg + b"\r\n")
            await asyncio.sleep(0.03)

    def start(self, port: int) -> None:
        async def up() -> None:
            app = web.Application()
            app.router.add_get("/stream.mjpg", self._stream)
            self.runner = web.AppRunner(app, shutdown_timeout=0.1)
            await self.runner.setup()
            await web.TCPSite(self.runner, "127.0.0.1", port).start()

        asyncio.run_coroutine_threadsafe(up(), self.loop).result(5)

    def stop(self) -> None:
        assert self.runner is not None
        asyncio.run_coroutine_threadsafe(self.runner.cleanup(), self.loop).result(5)


@pytest.mark.slow
def test_http_stream_reconnects(scene: SyntheticScene) -> None:
    from nerfoot.cli.cmd_bench_transport import free_port

    server = _MjpegServer(scene.render([Pose2D(1.0, 0.0, 0.0)]))
    port = free_port()
    server.start(port)
    cfg = _camera(
        f"http://127.0.0.1:{port}/stream.mjpg",
        read_timeout_s=0.5,
        open_timeout_s=0.5,
        backoff_min_s=0.1,
        backoff_max_s=0.2,
    )
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        wait(lambda: reader.counters.frames >= 5)
        assert reader.source.live and not reader.source.paced
        server.stop()  # the camera goes away
        wait(lambda: reader.counters.errors >= 1)
        server.start(port)  # and comes back
        seen = reader.counters.frames
        wait(lambda: reader.counters.frames > seen + 5, timeout=10)
        assert reader.counters.reconnects >= 1
        assert reader.take() is not None
    finally:
        reader.stop()
        server.loop.call_soon_threadsafe(server.loop.stop)
