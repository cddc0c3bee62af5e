"""Camera readers on real files through OpenCV: newest frame only, counters, reconnects."""

from __future__ import annotations

import asyncio
import itertools
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from aiohttp import web

from edge_runtime.config import CameraConfig
from edge_runtime.sources.base import CameraSource, Image, create_source
from edge_runtime.sources.noise import ReadNoise
from edge_runtime.sources.reader import CameraReader
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D
from tests.edge.harness import camera_config, wait

pytestmark = pytest.mark.gateway


def test_video_file_newest_frame_and_drops(tmp_path: Path, scene: SyntheticScene) -> None:
    video = tmp_path / "walk.avi"
    poses = [Pose2D(0.5 + 0.05 * i, 0.0, 0.0) for i in range(20)]
    scene.write_video(str(video), poses, fps=30)
    reader = CameraReader("cam0", create_source(camera_config(str(video), fps=60.0)))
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


@pytest.mark.parametrize("acceleration", ["any", "none"])
def test_hardware_decoding_is_asked_for_and_software_decodes_where_there_is_none(
    tmp_path: Path, scene: SyntheticScene, acceleration: str
) -> None:
    video = tmp_path / "walk.avi"
    scene.write_video(str(video), [Pose2D(0.5 + 0.05 * i, 0.0, 0.0) for i in range(5)], fps=15)
    source = create_source(camera_config(str(video), options={"hw_acceleration": acceleration}))
    source.open()
    try:
        images = [source.read() for _ in range(5)]
    finally:
        source.close()
    plain = cv2.VideoCapture(str(video))
    expected = [plain.read()[1] for _ in range(5)]
    plain.release()
    assert all(np.array_equal(a, b) for a, b in zip(images, expected, strict=True))


def test_folder_source_loops(tmp_path: Path, scene: SyntheticScene) -> None:
    for i in range(3):  # three different pictures: the same one again would be a repeat
        cv2.imwrite(str(tmp_path / f"{i:04d}.png"), scene.render([Pose2D(1.0 + 0.1 * i, 0.0, 0.0)]))
    cfg = camera_config(str(tmp_path), kind="folder", fps=100.0, loop=True)
    reader = CameraReader("cam0", create_source(cfg))
    reader.start()
    try:
        wait(lambda: reader.counters.frames >= 7)
    finally:
        reader.stop()
    assert reader.counters.reconnects >= 2  # a looped source is reopened at its end


def test_missing_source_retries_with_backoff(tmp_path: Path) -> None:
    cfg = camera_config(str(tmp_path / "none.avi"), backoff_min_s=0.05, backoff_max_s=0.1)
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
    reader = CameraReader("cam0", create_source(camera_config(str(video), stall_s=0.1, fps=30.0)))
    now = time.monotonic()
    assert reader.check_stall(now + 1.0)
    assert reader.check_stall(now + 1.1)
    assert reader.counters.stalls == 1


class _MjpegServer:
    """An HTTP MJPEG stream (what IP cameras serve) on 127.0.0.1, that can go away. It cycles
    through pictures with sensor noise, as a real camera does (one picture would repeat)."""

    def __init__(self, image: npt.NDArray[np.uint8]) -> None:
        noise = ReadNoise(2.0, seed=0)
        self.jpegs = [cv2.imencode(".jpg", noise.apply(image))[1].tobytes() for _ in range(8)]
        self.loop = asyncio.new_event_loop()
        self.runner: web.AppRunner | None = None
        threading.Thread(target=self.loop.run_forever, daemon=True).start()

    async def _stream(self, request: web.Request) -> web.StreamResponse:
        r = web.StreamResponse(
            headers={"Content-Type": "multipart/x-mixed-replace; boundary=frame"}
        )
        await r.prepare(request)
        for i in itertools.count():
            jpeg = self.jpegs[i % len(self.jpegs)]
            head = f"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
            await r.write(head.encode() + jpeg + b"\r\n")
            await asyncio.sleep(0.03)
        return r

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
    from nerfoot.net import free_port

    server = _MjpegServer(scene.render([Pose2D(1.0, 0.0, 0.0)]))
    port = free_port()
    server.start(port)
    cfg = camera_config(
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


class _Replay(CameraSource):
    """Hands out the given pictures in turn, then the last one for ever, each with the given
    stream timestamp (what a decoder stuck on its last picture does)."""

    def __init__(self, cfg: CameraConfig, images: list[Image], stamps: list[float]) -> None:
        super().__init__(cfg, {})
        self.images, self.stamps, self.i = images, stamps, 0

    def open(self) -> None:
        """Nothing to open."""

    def read(self) -> Image | None:
        """The next picture (the last one again once all were read)."""
        self.i += 1
        return self.images[min(self.i, len(self.images)) - 1]

    def stream_ms(self) -> float | None:
        """The timestamp of the picture read last."""
        return self.stamps[min(self.i, len(self.stamps)) - 1]

    def close(self) -> None:
        """Nothing to close."""


def _pictures(scene: SyntheticScene, n: int) -> list[Image]:
    return [scene.render([Pose2D(0.8 + 0.05 * i, 0.0, 0.0)]) for i in range(n)]


def test_repeated_picture_is_not_a_new_frame(scene: SyntheticScene) -> None:
    cfg = camera_config("replay", fps=120.0, stall_s=0.3)
    reader = CameraReader("cam0", _Replay(cfg, _pictures(scene, 3), [0.0]))
    reader.start()
    try:
        wait(lambda: reader.counters.repeats >= 20, what="repeats")
        assert reader.counters.frames == 3  # the frozen picture was published once only
        wait(lambda: reader.check_stall(time.monotonic()), what="a stall")  # no new frames
    finally:
        reader.stop()
    assert reader.latest() is not None and reader.latest().seq == 2  # type: ignore[union-attr]


def test_stream_timestamp_that_does_not_advance_is_a_repeat(scene: SyntheticScene) -> None:
    noise = ReadNoise(1.0, seed=1)
    images = [noise.apply(img) for img in _pictures(scene, 6)]
    # 0 = the backend has no timestamp (never judged); then 40, 80, then stuck at 80
    stamps = [0.0, 40.0, 80.0, 80.0, 80.0, 120.0]
    reader = CameraReader("cam0", _Replay(camera_config("replay", fps=120.0), images, stamps))
    reader.start()
    try:
        wait(lambda: reader.counters.repeats >= 5, what="repeats")
    finally:
        reader.stop()
    assert reader.counters.frames == 4  # 0, 40, 80 and 120 ms; the two stuck at 80 refused


def test_frozen_video_file_is_seen_through_opencv(tmp_path: Path, scene: SyntheticScene) -> None:
    video = tmp_path / "frozen.avi"
    scene.write_video(str(video), [Pose2D(0.9, 0.1, 0.2)] * 10, fps=30)
    reader = CameraReader("cam0", create_source(camera_config(str(video), fps=120.0)))
    reader.start()
    try:
        wait(lambda: reader.finished, what="the end of the file")
    finally:
        reader.stop()
    assert (reader.counters.frames, reader.counters.repeats) == (1, 9)


def test_simulated_camera_has_sensor_noise(scene: SyntheticScene) -> None:
    from edge_runtime.synthetic.world import SyntheticWorld

    world = SyntheticWorld({"cam0": scene}, {"r1": Pose2D(1.0, 0.0, 0.0)})  # nothing moves
    frames = []
    for noise in (1.0, 0.0):
        cfg = camera_config("cam0", kind="synthetic", options={"noise": noise, "seed": 3})
        source = create_source(cfg, {"world": world})
        source.open()
        frames.append([source.read() for _ in range(3)])
    noisy, bare = frames
    assert all((a != b).any() for a, b in itertools.pairwise(noisy))  # never the same twice
    assert all((a == b).all() for a, b in itertools.pairwise(bare))
    assert np.abs(noisy[0].astype(int) - bare[0]).mean() < 1.5  # small beside the picture
