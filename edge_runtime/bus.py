"""The daemon's zenoh session: robot state out, goals and e-stop requests in.

Key expressions (`nerfoot/<robot>/cmd` and `nerfoot/<robot>/status` belong to the
drivers' signed wire protocol):
- `nerfoot/<robot>/edge/status`: JSON robot state, published by the daemon;
- `nerfoot/<robot>/goal`: JSON `{"camera": name, "waypoints": [[x, y], ...]}`;
- `nerfoot/<robot>/estop`: `stop` (or anything else) latches an e-stop, `clear` clears it.
An e-stop request is honoured unauthenticated: stopping is always safe; clearing it
only lets the supervisor's other checks decide again. Callbacks hand over to the loop
with `call_soon_threadsafe` and never block.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable, Iterable
from typing import Any

from edge_runtime.config import ZenohConfig
from nerfoot.errors import InputError

log = logging.getLogger(__name__)


class EdgeBus:
    """Publishes robot state and delivers goal and e-stop requests to the loop."""

    def __init__(
        self,
        config: ZenohConfig,
        robots: Iterable[str],
        loop: asyncio.AbstractEventLoop,
        on_goal: Callable[[str, Any], None],
        on_estop: Callable[[str, bool], None],
    ) -> None:
        import zenoh  # noqa: PLC0415  (only when the daemon opens its session)

        try:
            zconf = zenoh.Config.from_file(str(config.config)) if config.config else zenoh.Config()
            zconf.insert_json5("mode", json.dumps(config.mode))
            zconf.insert_json5("scouting/multicast/enabled", json.dumps(config.multicast_scouting))
            if config.connect:
                zconf.insert_json5("connect/endpoints", json.dumps(config.connect))
            if config.listen or config.config is None:
                listen = config.listen or ["tcp/127.0.0.1:0"]
                zconf.insert_json5("listen/endpoints", json.dumps(listen))
            self._session = zenoh.open(zconf)
        except zenoh.ZError as exc:
            # no e-stop channel, no daemon: a config problem the operator must fix
            raise InputError(f"cannot open the zenoh session: {exc}", field="zenoh") from None
        self._declared: list[Any] = []
        self._publishers: dict[str, Any] = {}
        for rid in robots:
            self._publishers[rid] = self._session.declare_publisher(f"nerfoot/{rid}/edge/status")
            self._declared.append(
                self._session.declare_subscriber(
                    f"nerfoot/{rid}/goal", self._goal_cb(rid, loop, on_goal)
                )
            )
            self._declared.append(
                self._session.declare_subscriber(
                    f"nerfoot/{rid}/estop", self._estop_cb(rid, loop, on_estop)
                )
            )

    @staticmethod
    def _goal_cb(rid: str, loop: asyncio.AbstractEventLoop, fn: Callable[[str, Any], None]) -> Any:
        def cb(sample: Any) -> None:
            try:
                goal = json.loads(sample.payload.to_bytes())
            except ValueError:
                log.warning("robot %s: goal is not JSON, ignored", rid)
                return
            loop.call_soon_threadsafe(fn, rid, goal)

        return cb

    @staticmethod
    def _estop_cb(
        rid: str, loop: asyncio.AbstractEventLoop, fn: Callable[[str, bool], None]
    ) -> Any:
        def cb(sample: Any) -> None:
            text = sample.payload.to_bytes().decode("utf-8", "replace").strip().lower()
            loop.call_soon_threadsafe(fn, rid, text != "clear")

        return cb

    def publish(self, rid: str, state: dict[str, Any]) -> None:
        """Put one robot's state (non-blocking)."""
        self._publishers[rid].put(json.dumps(state))

    def close(self) -> None:
        """Undeclare everything and close the session."""
        for d in self._declared:
            d.undeclare()
        for p in self._publishers.values():
            p.undeclare()
        self._session.close()  # type: ignore[no-untyped-call]
