"""HTTP: Prometheus `/metrics`, `/status` JSON and a live view page per camera (MJPEG).

Overlays are drawn and JPEG-encoded on a worker thread only while someone watches, at
`http.live_fps`, so the live view costs nothing on the control path.
"""

from __future__ import annotations

import asyncio
import html
import logging

from aiohttp import web
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from edge_runtime.daemon import EdgeDaemon
from edge_runtime.overlay import render_jpeg

log = logging.getLogger(__name__)

DAEMON = web.AppKey("daemon", EdgeDaemon)

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>NeRFoot live: {cam}</title>
<style>body{{font-family:sans-serif;background:#111;color:#ddd}} img{{max-width:100%}}
pre{{background:#222;padding:8px}}</style></head>
<body><h1>camera {cam}</h1>
<img id="frame" alt="live view of {cam}" src="/live/{cam}/stream.mjpg"
 onload="document.body.dataset.frame = this.naturalWidth + 'x' + this.naturalHeight">
<p>green: drivable floor; cyan: segmented footprint; magenta: fitted footprint;
grey/red: safe/unsafe candidate arcs; blue: chosen arc</p>
<pre id="state">loading...</pre>
<script>
async function poll() {{
  try {{
    const s = await (await fetch('/status')).json();
    const robots = Object.values(s.robots).filter(r => r.camera === {cam_js} || r.camera === null);
    document.getElementById('state').textContent = JSON.stringify(
      {{ready: s.ready, camera: s.cameras[{cam_js}], robots: robots}}, null, 2);
  }} catch (e) {{ document.getElementById('state').textContent = 'status: ' + e; }}
  setTimeout(poll, 500);
}}
poll();
</script></body></html>
"""


async def _index(request: web.Request) -> web.Response:
    daemon = request.app[DAEMON]
    links = "".join(
        f'<li><a href="/live/{html.escape(c)}">{html.escape(c)}</a></li>'
        for c in daemon.config.cameras
    )
    body = f"<!doctype html><title>NeRFoot gateway</title><h1>cameras</h1><ul>{links}</ul>"
    body += '<p><a href="/status">/status</a> <a href="/metrics">/metrics</a></p>'
    return web.Response(text=body, content_type="text/html")


async def _status(request: web.Request) -> web.Response:
    return web.json_response(request.app[DAEMON].status())


async def _metrics(request: web.Request) -> web.Response:
    data = generate_latest(request.app[DAEMON].metrics.registry)
    return web.Response(body=data, headers={"Content-Type": CONTENT_TYPE_LATEST})


def _camera(request: web.Request) -> str:
    cam = request.match_info["camera"]
    if cam not in request.app[DAEMON].config.cameras:
        raise web.HTTPNotFound(text=f"no camera {cam!r}")
    return cam


async def _live(request: web.Request) -> web.Response:
    cam = _camera(request)
    page = _PAGE.format(cam=html.escape(cam), cam_js=repr(cam))
    return web.Response(text=page, content_type="text/html")


async def _frame(request: web.Request) -> web.Response:
    daemon, cam = request.app[DAEMON], _camera(request)
    jpeg = await asyncio.get_running_loop().run_in_executor(None, render_jpeg, daemon, cam)
    return web.Response(body=jpeg, content_type="image/jpeg")


async def _stream(request: web.Request) -> web.StreamResponse:
    daemon, cam = request.app[DAEMON], _camera(request)
    response = web.StreamResponse(
        headers={
            "Content-Type": "multipart/x-mixed-replace; boundary=frame",
            "Cache-Control": "no-cache",
        }
    )
    await response.prepare(request)
    period = 1.0 / daemon.config.http.live_fps
    loop = asyncio.get_running_loop()
    try:
        while True:
            jpeg = await loop.run_in_executor(None, render_jpeg, daemon, cam)
            head = f"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
            await response.write(head.encode() + jpeg + b"\r\n")
            await asyncio.sleep(period)
    except ConnectionResetError:
        log.debug("live view client of %s went away", cam)
    return response


def make_app(daemon: EdgeDaemon) -> web.Application:
    """The aiohttp application of one daemon."""
    app = web.Application()
    app[DAEMON] = daemon
    app.router.add_get("/", _index)
    app.router.add_get("/status", _status)
    app.router.add_get("/metrics", _metrics)
    app.router.add_get("/live/{camera}", _live)
    app.router.add_get("/live/{camera}/frame.jpg", _frame)
    app.router.add_get("/live/{camera}/stream.mjpg", _stream)
    return app


async def start_http(daemon: EdgeDaemon) -> web.AppRunner:
    """Serve the app on `http.host:http.port`; the bound port goes to `daemon.http_port`."""
    runner = web.AppRunner(make_app(daemon), handle_signals=False, shutdown_timeout=1.0)
    await runner.setup()
    site = web.TCPSite(runner, daemon.config.http.host, daemon.config.http.port)
    await site.start()
    server = site._server  # aiohttp exposes the bound port only through the server
    sockets = getattr(server, "sockets", None) or []
    daemon.http_port = sockets[0].getsockname()[1] if sockets else daemon.config.http.port
    log.info(
        "http on %s:%d (/status, /metrics, /live/<camera>)",
        daemon.config.http.host,
        daemon.http_port,
    )
    return runner
