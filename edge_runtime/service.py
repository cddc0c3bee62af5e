"""The daemon under systemd (`Type=notify`): READY=1 once it can drive, WATCHDOG=1 only
while every worker makes progress, STATUS= as one line, STOPPING=1 on the way out.

The pings come from a task on the daemon's event loop, so a blocked loop stops them by
itself; the daemon's `hung` names any other worker (the supervisor's tick, a camera's
reader thread, a frame stuck in inference or planning) silent for half the watchdog
period, and while one is, no ping goes out: systemd restarts the service at the end of
the period, and the robot's own watchdog has stopped the robot long before.
"""

from __future__ import annotations

import asyncio
import logging
import time

from edge_runtime.daemon import EdgeDaemon
from edge_runtime.notify import Notifier

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 1.0
"""how often STATUS= is refreshed (and the pings' longest interval without a watchdog)"""
PINGS_PER_PERIOD = 4
"""pings sent per watchdog period while healthy: twice the protocol's minimum of two, so
one late tick of a busy loop still lands within the half period"""


async def report_to_systemd(daemon: EdgeDaemon, notifier: Notifier) -> None:
    """Run beside `daemon` until cancelled: readiness, watchdog pings and status."""
    period = notifier.watchdog_s
    tick = STATUS_PERIOD_S if period is None else min(STATUS_PERIOD_S, period / PINGS_PER_PERIOD)
    limit = None if period is None else period / 2
    ready = False
    status = ""
    hung_before: list[str] = []
    while True:
        now = time.monotonic()
        waiting = daemon.not_ready()
        line = daemon.summary(now) if waiting is None else f"not ready: {waiting}"
        fields: dict[str, str | int] = {}
        if waiting is None and not ready:
            ready = True
            fields["READY"] = 1
            log.info("ready: %s", line)
        if limit is not None:  # pinged while starting too: a hung start is a hang
            hung = daemon.hung(now, limit)
            if hung and hung != hung_before:
                log.error("no progress for %.1f s: %s; watchdog pings withheld", limit, hung)
            hung_before = hung
            if hung:
                line = f"hung: {', '.join(hung)}; {line}"
            else:
                fields["WATCHDOG"] = 1
        if line != status:
            fields["STATUS"] = line
            status = line
        if fields:
            notifier.send(**fields)
        await asyncio.sleep(tick)
