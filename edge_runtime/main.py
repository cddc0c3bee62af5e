"""Run the daemon as a process: config up front, uvloop when installed, signals."""

from __future__ import annotations

import asyncio
import logging
import signal
from pathlib import Path

from edge_runtime.config import load_config
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.web import start_http

log = logging.getLogger(__name__)


async def serve(daemon: EdgeDaemon) -> None:
    """Run `daemon` with its HTTP server until SIGTERM or SIGINT (stop commands first)."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, daemon.stop)
    runner = await start_http(daemon)
    try:
        await daemon.run()
    finally:
        await runner.cleanup()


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
