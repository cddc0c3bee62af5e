"""`nerfoot edge run` under a service manager: a test plays systemd with its own datagram
socket in `$NOTIFY_SOCKET` and `$WATCHDOG_USEC` set, as systemd sets them (issue 29).

The camera worker is made to hang for real: the camera is an image folder, and a FIFO
named like an image joins it, so the reader thread blocks opening it until the test lets
it go.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import pytest

from edge_runtime.notify import Notifier
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import edge_process, http_json, link_options, receiver, wait, write_toml

pytestmark = [pytest.mark.gateway, pytest.mark.slow, pytest.mark.process]

WATCHDOG_S = 2.0
HALF_S = WATCHDOG_S / 2


class Manager:
    """The service manager's end of `$NOTIFY_SOCKET`: every notification, timed."""

    def __init__(self, path: Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.messages: list[tuple[float, dict[str, str]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            fields = dict(line.split("=", 1) for line in data.decode().splitlines())
            self.messages.append((time.monotonic(), fields))

    def times(self, key: str, after: float = 0.0) -> list[float]:
        """When `key` was sent, after `after`."""
        return [t for t, f in list(self.messages) if key in f and t > after]

    def statuses(self) -> list[str]:
        """Every STATUS= line, in order."""
        return [f["STATUS"] for _, f in list(self.messages) if "STATUS" in f]

    def close(self) -> None:
        """Stop listening."""
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


@contextmanager
def managed(path: Path) -> Iterator[Manager]:
    """A Manager listening on `path` for the duration."""
    manager = Manager(path)
    try:
        yield manager
    finally:
        manager.close()


def _gaps(times: list[float]) -> list[float]:
    return [b - a for a, b in itertools.pairwise(times)]


def test_ready_watchdog_hang_and_stopping(
    tmp_path: Path,
    scene: SyntheticScene,
    key_file: Path,
    make_config: Callable[..., dict[str, Any]],
) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"{i:04d}.png"), scene.render([Pose2D(1.0, 0.0, 0.0)]))
    port, http = free_port(), free_port()
    raw = make_config(str(frames), http__port=http)
    raw["cameras"]["cam0"].update(kind="folder", loop=True)
    raw["robots"]["r1"]["options"] = link_options(port)
    cfg = write_toml(tmp_path / "edge.toml", raw)
    env = {
        "NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
        "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6)),
    }
    fifo = frames / "9999.png"
    with (
        managed(tmp_path / "notify.sock") as manager,
        receiver("r1", key_file, port) as robot,
        edge_process(cfg, env) as edge,
    ):
        ready_t = wait(lambda: manager.times("READY")[:1], timeout=30, what="READY=1")[0]
        status = http_json(http)
        assert status["ready"] and status["bundle"]["ok"]
        assert manager.statuses()[0].startswith("not ready"), manager.statuses()
        b = status["bundle"]
        identity = f"bundle {b['robot']} {b['sha256'][:12]} {b['created']}; cameras: cam0"
        assert any(s.startswith(identity) for s in manager.statuses()), manager.statuses()
        wait(lambda: manager.times("WATCHDOG", ready_t + 3 * WATCHDOG_S), what="3 periods")
        pings = manager.times("WATCHDOG", ready_t)
        assert max(_gaps(pings)) <= HALF_S, _gaps(pings)

        os.mkfifo(fifo)  # the reader lists it at the folder's end, and blocks opening it
        hang_t = time.monotonic()
        wait(lambda: any("hung: camera cam0 reader" in s for s in manager.statuses()))
        time.sleep(WATCHDOG_S)
        last = manager.times("WATCHDOG")[-1]
        assert time.monotonic() - last > WATCHDOG_S, "pings went on through the hang"
        assert last < hang_t + HALF_S + 0.5

        writer = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # let the reader go
        fifo.unlink()
        os.close(writer)
        wait(lambda: manager.times("WATCHDOG", time.monotonic() - 0.1), what="pings again")

        t_term = time.monotonic()
        edge.proc.send_signal(signal.SIGTERM)
        assert edge.proc.wait(timeout=15) == 0
        assert manager.times("STOPPING", t_term)
        assert robot.first({"stop"}, t_term) is not None
    assert "watchdog pings withheld" in edge.stderr


def test_notifier_speaks_the_protocol_and_is_silent_without_a_manager(tmp_path: Path) -> None:
    assert not Notifier({}).enabled and not Notifier({}).send(READY=1)
    assert Notifier({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "1"}).watchdog_s is None
    with managed(tmp_path / "n.sock") as manager:
        notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "n.sock"), "WATCHDOG_USEC": "5e6"})
        assert notifier.watchdog_s is None  # not an integer: no watchdog
        assert notifier.send(READY=1, STATUS="two\nlines")
        wait(lambda: manager.messages, what="the datagram")
        assert manager.messages[0][1] == {"READY": "1", "STATUS": "two lines"}
        notifier.close()
