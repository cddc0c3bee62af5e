"""Zenoh traffic per robot: one subscriber on `nerfoot/<robot>/**` per robot, counting the
samples and their payload bytes by key (`cmd`, `status`, `edge/status`, `view/<gateway>`,
`goal`, `estop`). Payload bytes are what the application puts; zenoh's own framing, the
liveliness tokens and queries are not counted."""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterable
from typing import Any

from nerfoot.site.soak.router import client_session


class TrafficCounter:
    """Counts samples and payload bytes per robot and key suffix, on a client session of
    the router."""

    def __init__(self, router: str, robots: Iterable[str]) -> None:
        self._session: Any = client_session(router)
        self._lock = threading.Lock()
        self.messages: Counter[tuple[str, str]] = Counter()
        self.bytes: Counter[tuple[str, str]] = Counter()
        self._subscribers: list[Any] = [
            self._session.declare_subscriber(f"nerfoot/{rid}/**", self._count) for rid in robots
        ]

    def _count(self, sample: Any) -> None:
        _, robot, suffix = str(sample.key_expr).split("/", 2)
        size = len(sample.payload.to_bytes())
        with self._lock:
            self.messages[robot, suffix] += 1
            self.bytes[robot, suffix] += size

    def reset(self) -> None:
        """Count from now on."""
        with self._lock:
            self.messages.clear()
            self.bytes.clear()

    def per_robot(self, robot: str, seconds: float) -> dict[str, Any]:
        """Messages and bytes per second on the robot's keys, in all and by key suffix."""
        with self._lock:
            keys = sorted(s for r, s in self.messages if r == robot)
            by_key = {
                s: {
                    "msgs_per_s": round(self.messages[robot, s] / seconds, 1),
                    "bytes_per_s": round(self.bytes[robot, s] / seconds, 1),
                    "mean_bytes": round(self.bytes[robot, s] / self.messages[robot, s], 1),
                }
                for s in keys
            }
            msgs = sum(self.messages[robot, s] for s in keys)
            size = sum(self.bytes[robot, s] for s in keys)
        return {
            "msgs_per_s": round(msgs / seconds, 1),
            "bytes_per_s": round(size / seconds, 1),
            "by_key": by_key,
        }

    def close(self) -> None:
        """Undeclare and close the session."""
        for sub in self._subscribers:
            sub.undeclare()
        self._session.close()
