"""Cameras served as MJPEG over HTTP (multipart/x-mixed-replace), as many IP cameras do.

Each `GET /<camera>.mjpg` streams the newest picture `frames(camera)` returns, JPEG encoded,
at the camera's rate. A picture is encoded once per period and shared by every client. A
camera marked `disconnected` closes its open streams and refuses new ones (503) until it
is back, as a camera that lost power or network does.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

log = logging.getLogger(__name__)

BOUNDARY = "nerfootframe"
JPEG_QUALITY = 85
"""Quality of the served JPEG: what an IP camera's default profile gives."""

Picture = npt.NDArray[np.uint8]


class MjpegServer:
    """An HTTP server on 127.0.0.1 streaming each camera of `fps` (camera -> rate)."""

    def __init__(self, fps: Mapping[str, float], frames: Callable[[str], Picture]) -> None:
        self.fps = dict(fps)
        self.frames = frames
        self.disconnected: set[str] = set()
        self._lock = threading.Lock()
        self._jpeg: dict[str, tuple[float, bytes]] = {}
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                server._serve(self)

            def log_message(self, format: str, *args: Any) -> None:
                log.debug("mjpeg: %s", format % args)

        self._http = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._http.daemon_threads = True
        self._thread = threading.Thread(target=self._http.serve_forever, daemon=True)

    @property
    def port(self) -> int:
        """The port it listens on."""
        return int(self._http.server_address[1])

    def url(self, camera: str) -> str:
        """The stream's URL."""
        return f"http://127.0.0.1:{self.port}/{camera}.mjpg"

    def start(self) -> MjpegServer:
        """Start serving."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving and close every stream."""
        self._http.shutdown()
        self._http.server_close()

    def _jpeg_of(self, camera: str, now: float) -> bytes:
        """The camera's picture of this period, encoded once for every client."""
        with self._lock:
            t, data = self._jpeg.get(camera, (-1.0, b""))
            if now - t < 0.5 / self.fps[camera]:
                return data
            ok, buf = cv2.imencode(
                ".jpg", self.frames(camera), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
            )
            data = buf.tobytes() if ok else data
            self._jpeg[camera] = (now, data)
            return data

    def _serve(self, request: BaseHTTPRequestHandler) -> None:
        camera = request.path.lstrip("/").removesuffix(".mjpg")
        if camera not in self.fps or camera in self.disconnected:
            request.send_error(404 if camera not in self.fps else 503)
            return
        request.send_response(200)
        request.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        request.send_header("Cache-Control", "no-cache")
        request.end_headers()
        period = 1.0 / self.fps[camera]
        next_t = time.monotonic()
        try:
            while camera not in self.disconnected:
                data = self._jpeg_of(camera, time.monotonic())
                head = (
                    f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                    f"Content-Length: {len(data)}\r\n\r\n"
                ).encode()
                request.wfile.write(head + data + b"\r\n")
                request.wfile.flush()
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))
        except (BrokenPipeError, ConnectionResetError):
            log.debug("mjpeg: %s client went away", camera)
