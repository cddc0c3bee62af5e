"""Run the daemon as a process: config up front, uvloop when installed, signals."""

from __future__ import annotations

import asyncio
import functools
import logging
import signal
import time
from pathlib import Path

from edge_runtime.config import load_config
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.notify import Notifier
from edge_runtime.service import report_to_systemd
from edge_runtime.web import start_http

log = logging.getLogger(__name__)


async def serve(daemon: EdgeDaemon, notifier: Notifier | None = None) -> None:
    """Run `daemon` with its HTTP server until SIGTERM or SIGINT (stop commands first),
    reporting to systemd where it listens (`edge_runtime.service`)."""
    loop = asyncio.get_running_loop()
    notifier = notifier or Notifier()

    reloads: set[asyncio.Task[bool]] = set()
    daemon.reloader = functools.partial(_reload, daemon, notifier)  # `nerfoot edge reload` too

    def on_signal() -> None:
        notifier.send(STOPPING=1, STATUS="stopping: robots sent a stop")
        daemon.stop()

    def on_reload() -> None:
        task = loop.create_task(daemon.reloader())
        reloads.add(task)  # the loop keeps only weak references to tasks
        task.add_done_callback(reloads.discard)

    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, on_signal)
    loop.add_signal_handler(signal.SIGHUP, on_reload)
    runner = await start_http(daemon)
    reporter = loop.create_task(report_to_systemd(daemon, notifier), name="systemd")
    try:
        await daemon.run()
    finally:
        reporter.cancel()
        await asyncio.gather(reporter, return_exceptions=True)
        await runner.cleanup()
        notifier.close()


async def _reload(daemon: EdgeDaemon, notifier: Notifier) -> bool:
    """SIGHUP (`systemctl reload`) or `nerfoot edge reload`: a new bundle beside the running
    one, then swapped in (True); systemd sees the unit reloading until it is done, either
    way."""
    notifier.send(RELOADING=1, MONOTONIC_USEC=time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000)
    swapped = await daemon.reload()
    state = "bundle reloaded" if swapped else "bundle reload refused, the old one runs"
    notifier.send(READY=1, STATUS=state)
    return swapped


def run_daemon(config_path: Path) -> int:
    """Validate the config (InputError, exit 2, before anything starts) and run."""
    config = load_config(config_path)
    try:
        import uvloop  # noqa: PLC0415  (optional speed-up)
    except ImportError:
        asyncio.run(serve(EdgeDaemon(config)))
    else:
        uvloop.run(serve(EdgeDaemon(config)))
    return 0
