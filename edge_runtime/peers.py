"""The other gateways' views of each robot, as they arrive on zenoh (edge_runtime.lease).

Key expressions:
- `nerfoot/<robot>/view/<gateway_id>`: JSON `{"score": s}`, a gateway's view score of the
  robot (0: it does not see it well enough to drive it), put every `lease.publish_ms`;
- `nerfoot/gateway/<gateway_id>`: each gateway's liveliness token (edge_runtime/fleet.py):
  when it goes (the gateway's session ended, or its process was killed and zenoh saw the
  link drop), that gateway's views are forgotten at once rather than when they time out.

Zenoh callbacks only store; the daemon's loop reads a copy (`of`).
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from typing import Any

from edge_runtime.lease import PeerView

log = logging.getLogger(__name__)


def view_key(robot: str, gateway: str) -> str:
    """Where `gateway` publishes its view of `robot`."""
    return f"nerfoot/{robot}/view/{gateway}"


GATEWAY_TOKENS = "nerfoot/gateway/*"
"""Every gateway's liveliness token (`edge_runtime.fleet.gateway_token_key`)."""


class PeerViews:
    """Other gateways' latest view score per robot (thread-safe; this gateway's own are
    ignored)."""

    def __init__(self, gateway: str) -> None:
        self.gateway = gateway
        self._views: dict[str, dict[str, PeerView]] = {}
        self._lock = threading.Lock()

    def put(self, robot: str, gateway: str, score: float, now: float) -> None:
        """Take one view (a NaN, negative or infinite score counts as none)."""
        if gateway == self.gateway:
            return
        ok = math.isfinite(score) and score >= 0.0
        with self._lock:
            self._views.setdefault(robot, {})[gateway] = PeerView(score if ok else 0.0, now)

    def drop(self, gateway: str) -> None:
        """Forget every view of `gateway` (its liveliness token went away)."""
        with self._lock:
            for views in self._views.values():
                views.pop(gateway, None)

    def of(self, robot: str) -> dict[str, PeerView]:
        """A copy of the peers' views of `robot`."""
        with self._lock:
            return dict(self._views.get(robot, {}))

    def on_view(self, sample: Any) -> None:
        """zenoh subscriber callback on `nerfoot/*/view/*`."""
        parts = str(sample.key_expr).split("/")
        if len(parts) != 4:
            return
        try:
            score = float(json.loads(sample.payload.to_bytes())["score"])
        except (ValueError, TypeError, KeyError):
            log.debug("a malformed view on %s", sample.key_expr)
            return
        self.put(parts[1], parts[3], score, time.monotonic())

    def on_alive(self, sample: Any) -> None:
        """zenoh liveliness subscriber callback on GATEWAY_TOKENS."""
        import zenoh  # noqa: PLC0415  (only where a session delivers samples)

        gateway = str(sample.key_expr).split("/")[2]
        if sample.kind == zenoh.SampleKind.DELETE and gateway != self.gateway:
            log.info("gateway %s is gone: its views are forgotten", gateway)
            self.drop(gateway)
