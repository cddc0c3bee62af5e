"""Closed-loop harness: a daemon, real zenoh links on 127.0.0.1, robot-side Receivers."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers import Receiver, Setpoint, load_key
from edge_runtime.config import EdgeConfig
from edge_runtime.synthetic.world import SyntheticWorld


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Robot:
    """What one robot's receiver applied: (monotonic t, setpoint)."""

    setpoints: list[Setpoint] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def since(self, t: float) -> list[Setpoint]:
        with self.lock:
            return [s for s in self.setpoints if s.t >= t]

    def first(self, reasons: set[str], after: float) -> Setpoint | None:
        return next((s for s in self.since(after) if s.reason in reasons), None)

    def driving(self, after: float) -> bool:
        return any(s.reason == "command" and abs(s.v) > 0.01 for s in self.since(after))


@contextmanager
def receiver(
    rid: str, key_file: Path, port: int, world: SyntheticWorld | None = None, timeout_s: float = 0.4
) -> Iterator[Robot]:
    """The robot side of robot `rid` on zenoh, listening on 127.0.0.1:`port`."""
    robot = Robot()

    def apply(sp: Setpoint) -> None:
        with robot.lock:
            robot.setpoints.append(sp)
        if world is not None:
            world.apply(rid, sp.v, sp.w)

    rx = Receiver(
        "zenoh",
        rid,
        load_key(key_file),
        options={"listen": [f"tcp/127.0.0.1:{port}"]},
        timeout_s=timeout_s,
        output=apply,
    )
    with rx:
        yield robot


def link_options(port: int) -> dict[str, Any]:
    """The gateway's zenoh options to reach a receiver on `port`."""
    return {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}


def wait(pred: Any, timeout: float = 10.0, what: str = "condition") -> Any:
    """Poll `pred` until truthy (real time: these are end-to-end tests)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = pred()
        if value:
            return value
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


def config(raw: dict[str, Any]) -> EdgeConfig:
    """Validate a config dict (paths already absolute)."""
    return EdgeConfig.model_validate(raw)


class DaemonThread:
    """Runs an EdgeDaemon (with its HTTP server) on an event loop in a thread."""

    def __init__(self, daemon: Any, http: bool = False) -> None:
        import asyncio

        self.daemon = daemon
        self.http = http
        self.loop = asyncio.new_event_loop()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, daemon=True)

    def _main(self) -> None:
        import asyncio

        from edge_runtime.web import start_http

        async def body() -> None:
            runner = await start_http(self.daemon) if self.http else None
            try:
                await self.daemon.run()
            finally:
                if runner is not None:
                    await runner.cleanup()

        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_until_complete(body())
        except BaseException as exc:
            self.error = exc
        finally:
            self.loop.close()

    def __enter__(self) -> DaemonThread:
        self._thread.start()
        wait(
            lambda: self.daemon.ready or self.daemon.bundle_error or self.error, what="daemon start"
        )
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        if self._thread.is_alive():
            self.loop.call_soon_threadsafe(self.daemon.stop)
            self._thread.join(10)
        if self.error is not None:
            raise self.error
