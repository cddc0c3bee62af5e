"""The sender side of freshness: a session id and a counter that never goes backwards."""

from __future__ import annotations

import secrets
import threading
import time


class SendCounter:
    """Issues (session, seq) pairs for one link end.

    `seq` is at least the wall-clock time in microseconds and always one more than the last,
    so a restarted sender starts above anything it sent before (docs/protocol.md, "Freshness").
    """

    def __init__(self) -> None:
        self.session = secrets.randbits(32) or 1
        self._last = 0
        self._lock = threading.Lock()

    def next(self) -> int:
        """The next counter value (thread-safe)."""
        with self._lock:
            self._last = max(self._last + 1, time.time_ns() // 1000)
            return self._last
