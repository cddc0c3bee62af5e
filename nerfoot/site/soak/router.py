"""The site's zenoh router as a process: `python -m nerfoot.site.soak.router ENDPOINT`.

Every party (gateway, robot, operator) is its client, so killing this process cuts every
link at once (the soak's "link cut"); started again on the same endpoint, the clients
reconnect. It runs until SIGTERM.
"""

from __future__ import annotations

import json
import signal
import sys
import threading

import zenoh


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
