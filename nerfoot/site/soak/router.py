"""The site's zenoh router as a process: `python -m nerfoot.site.soak.router ENDPOINT`.

Every party (gateway, robot, operator) is its client, so killing this process cuts every
link at once (the soak's "link cut"); started again on the same endpoint, the clients
reconnect. It runs until SIGTERM.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import zenoh

log = logging.getLogger(__name__)


def client_session(endpoint: str) -> Any:
    """A zenoh client session on the router at `endpoint` (a context manager)."""
    from drivers.zenoh.transport import ZenohOptions, session_config  # noqa: PLC0415

    options = ZenohOptions.model_validate({"mode": "client", "connect": [endpoint]})
    return zenoh.open(session_config(options))


def put_goals(endpoint: str, robot: str, frames: Sequence[bytes]) -> None:
    """Operator-signed goal frames put on `nerfoot/<robot>/goal` through the router, as
    `nerfoot goal` does (once a gateway subscribes, or after 2 s); a router that is down
    (a link cut) is logged, and the goals are the caller's to send again."""
    try:
        with client_session(endpoint) as session:
            publisher: Any = session.declare_publisher(f"nerfoot/{robot}/goal", express=True)
            end = time.monotonic() + 2.0
            while not publisher.matching_status.matching and time.monotonic() < end:
                time.sleep(0.01)
            for frame in frames:
                publisher.put(frame)
    except zenoh.ZError as exc:
        log.info("goal not sent: %s", exc)


def main(endpoint: str) -> int:
    """Route on `endpoint` (tcp/127.0.0.1:PORT, no multicast scouting) until SIGTERM."""
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    with zenoh.open(conf):
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        done.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
