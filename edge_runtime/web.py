"""HTTP: the operator page at `/`, Prometheus `/metrics`, `/status` JSON, a live view per
camera (MJPEG), an e-stop button's `POST /robots/<robot>/estop`, and for the operator
page's signed messages `POST /robots/<robot>/operator` and `/live/<camera>/floor`.

The operator page is plain files in `edge_runtime/operator_page/` (no build step, nothing
fetched from elsewhere, so it works offline on the gateway), served under `/ui/`: every
camera's live view, each robot's state polled from /status, and an e-stop per robot. With
the operator key typed in, the browser signs e-stop releases and goals itself (WebCrypto's
HMAC, drivers/operator.py's frame): the key never leaves the browser, and the daemon
verifies the frame exactly as one that came on zenoh (`OperatorInbox.submit`). A goal is
clicked on a camera's view: `/live/<camera>/floor?u=&v=` turns the pixel into that
camera's floor frame.

Overlays are drawn and JPEG-encoded on a worker thread only while someone watches, at
`http.live_fps`, so the live view costs nothing on the control path; at most
`http.max_live_clients` watch at once. With `http.token_file` every page needs the token:
`Authorization: Bearer <token>` (Prometheus' `bearer_token_file`), or the `nerfoot_token`
cookie, which a browser gets by opening any page once with `?token=<token>` (redirected to
the same page without it, so the token stays out of history and referrers), except the
e-stop: stopping is always allowed, as on zenoh, so anyone who reaches the port may stop a
robot. No route but the operator frames' takes a request body: one is refused with 413 and
the connection closed unread, and a frame over REQUEST_BODY_MAX as well. Access logs name
the path without its query, so a token never reaches a log.
"""

from __future__ import annotations

import asyncio
import functools
import hmac
import html
import logging
import math
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Final

from aiohttp import web
from aiohttp.abc import AbstractAccessLogger
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from drivers import DriverError, load_key
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.mjpeg import stream_jpegs
from edge_runtime.overlay import render_jpeg
from nerfoot.errors import InputError
from nerfoot.geometry import image_to_floor

log = logging.getLogger(__name__)

DAEMON = web.AppKey("daemon", EdgeDaemon)
TOKEN = web.AppKey("token", str)
TOKEN_COOKIE = "nerfoot_token"
TOKEN_QUERY = "token"
REQUEST_BODY_MAX = 1024
"""aiohttp's client_max_size: the largest operator frame the page may post (a clear is 45
to 75 bytes with the robot id, the page's one-waypoint goal under 200); every other route
refuses any body"""
OPERATOR_ROUTE = "operator"
"""the one route that reads a body: a signed operator frame"""
PAGE_DIR: Final = Path(__file__).parent / "operator_page"
"""the operator page's files, served under /ui/"""
ESTOP_ROUTE = "estop"
"""the one route open without the token: stopping is always allowed"""
PAGE_POLICY = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
"""the operator page's Content-Security-Policy: its own files only, nothing inline"""

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>NeRFoot live: {cam}</title>
<style>body{{font-family:sans-serif;background:#111;color:#ddd}} img{{max-width:100%}}
pre{{background:#222;padding:8px}}</style></head>
<body><h1>camera {cam}</h1>
<img id="frame" alt="live view of {cam}" src="/live/{cam}/stream.mjpg"
 onload="document.body.dataset.frame = this.naturalWidth + 'x' + this.naturalHeight">
<p>green: drivable floor; cyan: segmented footprint; magenta: fitted footprint;
grey/red: safe/unsafe candidate arcs; blue: chosen arc; yellow: goal</p>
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


async def _index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(
        PAGE_DIR / "index.html", headers={"Content-Security-Policy": PAGE_POLICY}
    )


async def _operator(request: web.Request) -> web.Response:
    """A signed goal or e-stop release from the operator page, queued for the same
    verification as one from zenoh; 202 once queued (/status shows what it did)."""
    daemon, rid = request.app[DAEMON], _robot(request)
    frame = await request.read()  # 413 past REQUEST_BODY_MAX
    if daemon.bus is None:
        raise web.HTTPServiceUnavailable(text="operator messages need zenoh (zenoh.enabled)")
    kind = daemon.bus.inbox.submit(rid, frame)
    if kind is None:
        raise web.HTTPBadRequest(text="not a signed goal or e-stop release")
    return web.json_response({"robot": rid, "queued": kind.name.lower()}, status=202)


async def _floor(request: web.Request) -> web.Response:
    """The floor point (camera's floor frame, metres) under image pixel `u`, `v` of a
    camera's live view; 422 for a pixel above the horizon."""
    daemon, cam = request.app[DAEMON], _camera(request)
    try:
        uv = [float(request.query["u"]), float(request.query["v"])]
    except (KeyError, ValueError):
        raise web.HTTPBadRequest(text="u and v: pixel coordinates") from None
    pipe = daemon.pipelines.get(cam)
    if pipe is None or not all(math.isfinite(c) for c in uv):
        raise web.HTTPBadRequest(text="no camera model, or a pixel that is not finite")
    calibration = pipe.model.calibration
    x, y = image_to_floor(calibration.camera, calibration.T_cam_floor, [uv])[0]
    if not (math.isfinite(x) and math.isfinite(y)):
        raise web.HTTPUnprocessableEntity(text="that pixel is above the horizon")
    return web.json_response({"camera": cam, "x": float(x), "y": float(y)})


async def _estop(request: web.Request) -> web.Response:
    """Latch a robot's e-stop (the operator page's button); no token, no body, no release."""
    daemon, rid = request.app[DAEMON], _robot(request)
    log.info("http: e-stop of robot %s requested from %s", rid, request.remote)
    daemon.request_estop(rid)
    return web.json_response({"robot": rid, "estop": True})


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


def _robot(request: web.Request) -> str:
    rid = request.match_info["robot"]
    if rid not in request.app[DAEMON].channels:
        raise web.HTTPNotFound(text=f"no robot {rid!r}")
    return rid


async def _live(request: web.Request) -> web.Response:
    cam = _camera(request)
    page = _PAGE.format(cam=html.escape(cam), cam_js=repr(cam))
    return web.Response(text=page, content_type="text/html")


class LiveSlots:
    """Counts the live-view renders in progress (streams and single frames) against
    `http.max_live_clients`: each renders on the cores that run inference."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.active = 0

    def take(self) -> None:
        """Hold a slot, or raise 503 when all are taken."""
        if self.active >= self.limit:
            raise web.HTTPServiceUnavailable(
                text=f"live view: {self.limit} clients already (http.max_live_clients)",
                headers={"Retry-After": "5"},
            )
        self.active += 1

    def give(self) -> None:
        """Release a slot taken with `take`."""
        self.active -= 1


LIVE = web.AppKey("live", LiveSlots)


async def _frame(request: web.Request) -> web.Response:
    daemon, cam = request.app[DAEMON], _camera(request)
    slots = request.app[LIVE]
    slots.take()
    try:
        jpeg = await asyncio.get_running_loop().run_in_executor(None, render_jpeg, daemon, cam)
    finally:
        slots.give()
    return web.Response(body=jpeg, content_type="image/jpeg")


async def _stream(request: web.Request) -> web.StreamResponse:
    daemon, cam = request.app[DAEMON], _camera(request)
    slots = request.app[LIVE]
    slots.take()
    try:
        return await _stream_frames(request, daemon, cam)
    finally:
        slots.give()


async def _stream_frames(request: web.Request, daemon: EdgeDaemon, cam: str) -> web.StreamResponse:
    period = 1.0 / daemon.config.http.live_fps
    return await stream_jpegs(request, functools.partial(render_jpeg, daemon, cam), period)


@web.middleware
async def _no_body(request: web.Request, handler: Handler) -> web.StreamResponse:
    """413 for any request body, without reading it (with `lingering_time=0` the server
    closes the connection instead of draining the body), but on the operator route."""
    if request.body_exists and request.match_info.route.name != OPERATOR_ROUTE:
        response = web.Response(status=413, text="these routes take no request body")
        response.force_close()
        return response
    return await handler(request)


def _presented_token(request: web.Request) -> tuple[str, bool]:
    """The token the client presents and whether it came in the query string."""
    auth = request.headers.get("Authorization", "")
    scheme, _, value = auth.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip(), False
    if TOKEN_QUERY in request.query:
        return request.query[TOKEN_QUERY], True
    return request.cookies.get(TOKEN_COOKIE, ""), False


@web.middleware
async def _auth(request: web.Request, handler: Handler) -> web.StreamResponse:
    """With a token configured: 401 unless the request presents it (constant-time compare).
    A token in the query sets the cookie and redirects to the page without it."""
    token = request.app[TOKEN]
    if not token or request.match_info.route.name == ESTOP_ROUTE:
        return await handler(request)
    presented, in_query = _presented_token(request)
    if not hmac.compare_digest(presented.lower().encode(), token.encode()):
        log.debug("http: %s %s refused: no valid token", request.method, request.path)
        raise web.HTTPUnauthorized(
            text="token required (see http.token_file)",
            headers={"WWW-Authenticate": 'Bearer realm="nerfoot"'},
        )
    if in_query:
        query = request.rel_url.query.copy()
        del query[TOKEN_QUERY]
        response = web.Response(
            status=303, headers={"Location": str(request.rel_url.with_query(query))}
        )
        response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="Strict", path="/")
        return response
    return await handler(request)


async def _no_referrer(request: web.Request, response: web.StreamResponse) -> None:
    response.headers["Referrer-Policy"] = "no-referrer"


class AccessLog(AbstractAccessLogger):
    """One debug line per request: method, path without its query (never a token), status."""

    def log(self, request: web.BaseRequest, response: web.StreamResponse, time: float) -> None:
        """Log one finished request."""
        self.logger.debug(
            "%s %s %s %d %.1f ms",
            request.remote,
            request.method,
            request.path,
            response.status,
            time * 1e3,
        )


def load_token(path: Path | None) -> str:
    """The bearer token in `path` (a key file: mode 600, 64 hex digits, `nerfoot keygen`),
    as lowercase hex; empty when no file is configured (no authentication). A file that
    went bad since the config was checked is an InputError (exit 2), as at check time."""
    if path is None:
        return ""
    try:
        return load_key(path).hex()
    except DriverError as exc:
        raise InputError(str(exc), field="http.token_file") from None


def make_app(daemon: EdgeDaemon) -> web.Application:
    """The aiohttp application of one daemon (the token file is read here)."""
    http = daemon.config.http
    app = web.Application(middlewares=[_no_body, _auth], client_max_size=REQUEST_BODY_MAX)
    app[DAEMON] = daemon
    app[TOKEN] = load_token(http.token_file)
    app[LIVE] = LiveSlots(http.max_live_clients)
    app.on_response_prepare.append(_no_referrer)
    app.router.add_get("/", _index)
    app.router.add_get("/status", _status)
    app.router.add_get("/metrics", _metrics)
    app.router.add_get("/live/{camera}", _live)
    app.router.add_get("/live/{camera}/frame.jpg", _frame)
    app.router.add_get("/live/{camera}/stream.mjpg", _stream)
    app.router.add_post("/robots/{robot}/estop", _estop, name=ESTOP_ROUTE)
    app.router.add_post("/robots/{robot}/operator", _operator, name=OPERATOR_ROUTE)
    app.router.add_get("/live/{camera}/floor", _floor)
    app.router.add_static("/ui/", PAGE_DIR)
    return app


async def start_http(daemon: EdgeDaemon) -> web.AppRunner:
    """Serve the app on `http.host:http.port`; the bound port goes to `daemon.http_port`."""
    runner = web.AppRunner(
        make_app(daemon),
        handle_signals=False,
        shutdown_timeout=1.0,
        access_log_class=AccessLog,
        access_log=log,
        lingering_time=0,  # an unread body closes the connection: never drained
    )
    await runner.setup()
    site = web.TCPSite(runner, daemon.config.http.host, daemon.config.http.port)
    await site.start()
    server = site._server  # aiohttp exposes the bound port only through the server
    sockets = getattr(server, "sockets", None) or []
    daemon.http_port = sockets[0].getsockname()[1] if sockets else daemon.config.http.port
    log.info(
        "http on %s:%d (/status, /metrics, /live/<camera>; %s)",
        daemon.config.http.host,
        daemon.http_port,
        "token required" if daemon.config.http.token_file else "no token",
    )
    return runner
