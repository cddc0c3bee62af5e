"""Run an `EdgeDaemon` on an event loop of its own, in a thread of the calling process:
what in-process closed loops (`nerfoot soak`'s synthetic loop, the simulated site) and
tests drive the daemon with."""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Any

from edge_runtime.daemon import EdgeDaemon


class DaemonThread:
    """Runs an EdgeDaemon (optionally with its HTTP server) on an event loop in a thread;
    a context manager that waits until the daemon is ready (or refused its bundle)."""

    def __init__(self, daemon: EdgeDaemon, http: bool = False) -> None:
        self.daemon = daemon
        self.http = http
        self.loop = asyncio.new_event_loop()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="edge-daemon", daemon=True)

    def _main(self) -> None:
        from edge_runtime.web import start_http  # noqa: PLC0415  (aiohttp only with http)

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
        except BaseException as exc:  # handed to the caller's thread in stop()
            self.error = exc
        finally:
            self.loop.close()

    def start(self, timeout: float = 30.0) -> None:
        """Start the thread; return once the daemon is ready or has refused its bundle."""
        self._thread.start()
        end = time.monotonic() + timeout
        d = self.daemon
        while not (d.ready or d.bundle_error or self.error or not self._thread.is_alive()):
            if time.monotonic() > end:
                raise TimeoutError("edge daemon did not start")
            time.sleep(0.01)

    def call(self, fn: Any, *args: Any) -> None:
        """Run `fn(*args)` on the daemon's loop (thread-safe)."""
        self.loop.call_soon_threadsafe(fn, *args)

    def stop(self) -> None:
        """Stop the daemon (robots are sent stop first) and join; re-raise its error."""
        if self._thread.is_alive():
            self.loop.call_soon_threadsafe(self.daemon.stop)
            self._thread.join(15)
        if self.error is not None:
            raise self.error

    def __enter__(self) -> DaemonThread:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
