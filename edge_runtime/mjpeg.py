"""MJPEG over HTTP (multipart/x-mixed-replace): one JPEG part per period, for as long as the
client reads. Shared by the gateway's live view and `nerfoot record --preview`."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from aiohttp import web

log = logging.getLogger(__name__)

BOUNDARY = "frame"


async def stream_jpegs(
    request: web.Request, jpeg: Callable[[], bytes | None], period_s: float
) -> web.StreamResponse:
    """Answer `request` with the pictures `jpeg()` returns (run in the default executor, so
    drawing and encoding never block the loop), one every `period_s`; a None is skipped."""
    response = web.StreamResponse(
        headers={
            "Content-Type": f"multipart/x-mixed-replace; boundary={BOUNDARY}",
            "Cache-Control": "no-cache",
        }
    )
    await response.prepare(request)
    loop = asyncio.get_running_loop()
    try:
        while True:
            picture = await loop.run_in_executor(None, jpeg)
            if picture is not None:
                head = (
                    f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                    f"Content-Length: {len(picture)}\r\n\r\n"
                )
                await response.write(head.encode() + picture + b"\r\n")
            await asyncio.sleep(period_s)
    except ConnectionResetError:
        log.debug("MJPEG client %s went away", request.path)
    return response
