"""The sender side of freshness: a session id and a counter that is also a clock."""

from __future__ import annotations

import secrets
import threading
import time


class SendCounter:
    """Issues (session, seq) pairs for one link end.

    `seq` counts microseconds: the wall-clock time when the session opened plus the monotonic
    time since, and at least one more than the last value. So it strictly increases, it is a
    monotonic timestamp within a session, and a restarted sender starts above anything it
    sent before (docs/protocol.md, "Freshness").
    """

    def __init__(self) -> None:
        self.session = secrets.randbits(32) or 1
        self._anchor_us = time.time_ns() // 1000 - time.monotonic_ns() // 1000
        self._last = 0
        self._lock = threading.Lock()

    def next(self) -> int:
        """The next counter value (thread-safe)."""
        with self._lock:
            self._last = max(self._last + 1, self._anchor_us + time.monotonic_ns() // 1000)
            return self._last
