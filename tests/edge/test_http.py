"""The gateway's HTTP server with real parts: a daemon on a synthetic camera through the real
bundle, its aiohttp server on 127.0.0.1, and plain HTTP clients. A bearer token guards every
page, at most `http.max_live_clients` live views run at once, no request body is read, and a
bundle that cannot be read leaves the daemon serving `/status` with its robots stopped."""

from __future__ import annotations

import http.client
import json
import logging
import math
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.scene import SyntheticScene
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.formats.bundle import Bundle
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import config, link_options, wait

pytestmark = pytest.mark.gateway

TOKEN = "ab" * 32
GUARDED = ["/", "/ui/operator.js", "/status", "/metrics", "/live/cam0", "/live/cam0/frame.jpg"]


def _daemon(
    raw: dict[str, Any], scene: SyntheticScene, **http: Any
) -> tuple[EdgeDaemon, DaemonThread]:
    raw["cameras"]["cam0"]["kind"] = "synthetic"
    raw["robots"]["r1"]["options"] = link_options(free_port())  # nobody listens: fine
    raw["http"].update(http)
    world = SyntheticWorld({"cam0": scene}, {"r1": Pose2D(1.0, 0.2, 0.5)})
    daemon = EdgeDaemon(config(raw), context={"world": world})
    return daemon, DaemonThread(daemon, http=True)


@pytest.fixture
def token_file(tmp_path: Path) -> Path:
    path = tmp_path / "http.token"
    path.write_text(TOKEN + "\n")
    path.chmod(0o600)
    return path


@pytest.fixture
def served(
    scene: SyntheticScene, token_file: Path, make_config: Callable[..., dict[str, Any]]
) -> Iterator[int]:
    """A running daemon whose HTTP server wants the token; yields its port."""
    daemon, thread = _daemon(make_config("cam0"), scene, token_file=str(token_file))
    with thread:
        wait(lambda: daemon.http_port and daemon.pipelines["cam0"].latest, what="a frame")
        yield daemon.http_port


def _request(
    port: int, path: str, headers: dict[str, str] | None = None
) -> tuple[int, http.client.HTTPMessage, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", path, headers=headers or {})
        response = conn.getresponse()
        body = b"" if path.endswith(".mjpg") else response.read()
        return response.status, response.headers, body
    finally:
        conn.close()


def _bearer(token: str = TOKEN) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def test_token_guards_every_page(served: int) -> None:
    for path in [*GUARDED, "/live/cam0/stream.mjpg"]:
        status, headers, _ = _request(served, path)
        assert status == 401, path
        assert headers["WWW-Authenticate"].startswith("Bearer")
        assert _request(served, path, _bearer("cd" * 32))[0] == 401, path
        assert _request(served, path, {"Cookie": "nerfoot_token=" + "cd" * 32})[0] == 401
    for path in GUARDED:
        assert _request(served, path, _bearer())[0] == 200, path
        assert _request(served, path, {"Cookie": f"nerfoot_token={TOKEN}"})[0] == 200, path
    assert b'"bundle"' in _request(served, "/status", _bearer())[2]
    assert b"nerfoot_edge" in _request(served, "/metrics", _bearer())[2]


def test_token_in_query_sets_cookie_and_leaves_the_url(served: int) -> None:
    # the browser path: open /live/cam0?token=..., the page's own requests carry the cookie
    status, headers, _ = _request(served, f"/live/cam0?token={TOKEN}")
    assert status == 303
    assert headers["Location"] == "/live/cam0"
    cookie = headers["Set-Cookie"]
    assert cookie.startswith(f"nerfoot_token={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert headers["Referrer-Policy"] == "no-referrer"


def test_token_is_never_logged(served: int, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG):
        _request(served, f"/status?token={TOKEN}")
        _request(served, "/status", _bearer())
        _request(served, f"/status?token={'cd' * 32}")
        wait(lambda: "/status" in caplog.text, what="access log lines")
    assert TOKEN not in caplog.text and "cd" * 32 not in caplog.text


def _open_stream(port: int) -> tuple[http.client.HTTPConnection, int]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", "/live/cam0/stream.mjpg", headers=_bearer())
    response = conn.getresponse()
    if response.status == 200:
        assert response.read(8) == b"--frame\r"  # it streams
    return conn, response.status


def test_live_clients_beyond_the_limit_get_503(served: int) -> None:
    streams = [_open_stream(served) for _ in range(4)]
    try:
        assert [status for _, status in streams] == [200] * 4
        extra, status = _open_stream(served)
        extra.close()
        assert status == 503
        assert _request(served, "/live/cam0/frame.jpg", _bearer())[0] == 503
        assert _request(served, "/status", _bearer())[0] == 200  # the rest is served
        streams.pop()[0].close()
        # the server notices the closed stream at its next frame (live_fps)
        wait(lambda: _request(served, "/live/cam0/frame.jpg", _bearer())[0] == 200, 5, "a slot")
    finally:
        for conn, _ in streams:
            conn.close()


def test_request_body_is_refused_unread(served: int) -> None:
    # announce a 2.4 MB body and send none of it: 413 at once, the connection closed unread
    with socket.create_connection(("127.0.0.1", served), timeout=5) as sock:
        sock.sendall(
            b"POST /status HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 2400000\r\n"
            b"Content-Type: application/json\r\n\r\n{"
        )
        t0 = time.monotonic()
        reply = b""
        while chunk := sock.recv(4096):
            reply += chunk
        assert time.monotonic() - t0 < 2.0
    assert reply.startswith(b"HTTP/1.1 413")
    with socket.create_connection(("127.0.0.1", served), timeout=5) as sock:
        sock.sendall(
            b"GET /status HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n"
            b"100000\r\n" + b"x" * 1000
        )
        assert sock.recv(4096).startswith(b"HTTP/1.1 413")


def _post(port: int, path: str, body: bytes, headers: dict[str, str]) -> int:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("POST", path, body=body, headers=headers)
        return conn.getresponse().status
    finally:
        conn.close()


def test_the_operator_page_routes(served: int) -> None:
    # the signed-frame route: the token, a small body, and the daemon's zenoh inbox
    frame = "/robots/r1/operator"
    assert _post(served, frame, b"x", {}) == 401
    assert _post(served, frame, b"x" * 2000, _bearer()) == 413  # over REQUEST_BODY_MAX
    assert _post(served, frame, b"x", _bearer()) == 503  # zenoh disabled: no inbox
    assert _post(served, "/robots/nobody/operator", b"x", _bearer()) == 404
    # a pixel of the live view to the camera's floor frame
    status, _, body = _request(served, "/live/cam0/floor?u=320&v=400", _bearer())
    point = json.loads(body)
    assert status == 200 and point["camera"] == "cam0" and math.isfinite(point["x"])
    assert _request(served, "/live/cam0/floor?u=320&v=-100000", _bearer())[0] == 422  # sky
    for query in ("u=320", "u=nan&v=1", "u=a&v=1"):
        assert _request(served, f"/live/cam0/floor?{query}", _bearer())[0] == 400, query
    # the e-stop: no token, no body
    assert _post(served, "/robots/r1/estop", b"", {}) == 200


def _broken_bundles(bundle: Bundle, tmp: Path) -> dict[str, Path]:
    symlinked = tmp / "symlinked"
    shutil.copytree(bundle.root, symlinked)
    (symlinked / "model.int8.onnx").rename(tmp / "outside.onnx")
    (symlinked / "model.int8.onnx").symlink_to(tmp / "outside.onnx")
    too_long = tmp / "too-long"
    shutil.copytree(bundle.root, too_long)
    meta = json.loads((too_long / "bundle.json").read_text())
    meta["files"]["m" * 300] = "0" * 64  # ENAMETOOLONG: an OSError even for root
    (too_long / "bundle.json").write_text(json.dumps(meta))
    broken = {"symlinked": symlinked, "name too long": too_long}
    if os.geteuid() != 0:  # root reads a mode-000 file
        unreadable = tmp / "unreadable"
        shutil.copytree(bundle.root, unreadable)
        (unreadable / "model.int8.onnx").chmod(0)
        broken["mode 000"] = unreadable
    return broken


@pytest.mark.parametrize("case", ["symlinked", "name too long", "mode 000"])
def test_unreadable_bundle_keeps_the_daemon_serving(
    case: str,
    bundle: Bundle,
    scene: SyntheticScene,
    tmp_path: Path,
    make_config: Callable[..., dict[str, Any]],
) -> None:
    broken = _broken_bundles(bundle, tmp_path)
    if case not in broken:
        pytest.skip("root reads a mode-000 file")
    daemon, thread = _daemon(make_config("cam0", bundle__path=str(broken[case])), scene)
    with thread:
        wait(lambda: daemon.http_port, what="the HTTP server")

        def status() -> dict[str, Any]:
            return dict(json.loads(_request(daemon.http_port, "/status")[2]))

        wait(lambda: status()["robots"]["r1"]["stopped"] == "bundle_invalid", what="the stop")
        time.sleep(0.3)  # supervisor ticks go on: the daemon is still up
        assert thread.error is None
        assert status()["bundle"]["ok"] is False
        assert str(broken[case]) in status()["bundle"]["error"]


@pytest.mark.slow
@pytest.mark.skipif(
    shutil.which("chromium") is None and shutil.which("chromium-browser") is None,
    reason="chromium is not installed",
)
def test_live_view_with_token_in_headless_chromium(served: int) -> None:
    browser = str(shutil.which("chromium") or shutil.which("chromium-browser"))
    args = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=3000"]
    url = f"http://127.0.0.1:{served}/live/cam0?token={TOKEN}"
    dom = subprocess.run(
        [*args, "--dump-dom", url], capture_output=True, text=True, timeout=90, check=False
    )
    assert 'data-frame="640x480"' in dom.stdout, dom.stderr[-2000:]
