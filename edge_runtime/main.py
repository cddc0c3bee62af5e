"""Run the daemon as a process: config up front, uvloop when installed, signals."""

from __future__ import annotations

import asyncio
import logging
import signal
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

    def on_signal() -> None:
        notifier.send(STOPPING=1, STATUS="stopping: robots sent a stop")
        daemon.stop()

    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, on_signal)
    runner = await start_http(daemon)
    reporter = loop.create_task(report_to_systemd(daemon, notifier), name="systemd")
    try:
        await daemon.run()
    finally:
        reporter.cancel()
        await asyncio.gather(reporter, return_exceptions=True)
        await runner.cleanup()
        notifier.close()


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
