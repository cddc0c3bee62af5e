"""`nerfoot record --preview PORT`: what is being recorded, as an MJPEG page on
127.0.0.1:PORT (the gateway's MJPEG streamer, `edge_runtime.mjpeg`), served from a thread
of its own so the recording never waits on a viewer."""

from __future__ import annotations

import asyncio
import logging
import threading
from types import TracebackType

import cv2
from aiohttp import web

from edge_runtime.mjpeg import stream_jpegs
from edge_runtime.sources.base import Image
from nerfoot.errors import InputError

log = logging.getLogger(__name__)

PREVIEW_FPS = 5.0
"""Enough to aim the camera and watch the spin; each viewer's JPEG costs the recorder's CPU."""
JPEG_QUALITY = 80
SHUTDOWN_S = 1.0
"""How long a viewer's stream may take to end when the recording does."""
_PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>nerfoot record</title>
</head><body style="background:#111;color:#ddd;font-family:sans-serif">
<h1>recording</h1><img src="/stream.mjpg" alt="what is being recorded"
style="max-width:100%"></body></html>"""


class Preview:
    """An MJPEG page of the newest frame `show` was given, while inside `with`."""

    def __init__(self, port: int) -> None:
        self.port = port
        self._latest: Image | None = None
        self._loop = asyncio.new_event_loop()
        self._runner: web.AppRunner | None = None
        self._thread = threading.Thread(target=self._loop.run_forever, name="preview", daemon=True)

    def show(self, image: Image) -> None:
        """The frame to serve from now on."""
        self._latest = image

    def _jpeg(self) -> bytes | None:
        image = self._latest
        if image is None:
            return None
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        return data.tobytes() if ok else None

    async def _page(self, request: web.Request) -> web.Response:
        return web.Response(text=_PAGE, content_type="text/html")

    async def _stream(self, request: web.Request) -> web.StreamResponse:
        return await stream_jpegs(request, self._jpeg, 1.0 / PREVIEW_FPS)

    async def _start(self) -> None:
        app = web.Application()
        app.router.add_get("/", self._page)
        app.router.add_get("/stream.mjpg", self._stream)
        self._runner = web.AppRunner(app, handle_signals=False, shutdown_timeout=SHUTDOWN_S)
        await self._runner.setup()
        await web.TCPSite(self._runner, "127.0.0.1", self.port).start()

    def __enter__(self) -> Preview:
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self._start(), self._loop).result(timeout=10)
        except OSError as exc:
            self.__exit__(None, None, None)
            raise InputError(
                f"cannot serve on 127.0.0.1:{self.port} ({exc})", field="--preview"
            ) from None
        log.info("preview: http://127.0.0.1:%d/", self.port)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._runner is not None:
            asyncio.run_coroutine_threadsafe(self._runner.cleanup(), self._loop).result(10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()
