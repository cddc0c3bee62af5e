"""One robot's command channel: limits, stops with reasons, and the link's own thread.

Serial and CAN sends run in order on a worker thread per robot (a write may block; the
asyncio loop must not); zenoh puts, which never block, go out from the loop; opening and
closing links always use the thread. A failed send marks the
transport down (the supervisor then stops the robot for `transport_error`) and the link is
reopened with backoff on the supervisor's tick. While `estopped` is set the channel sends
nothing but e-stops, whatever it is asked to send (ISO 13850: only a reset releases).
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from drivers import CommandLink, DriverError
from edge_runtime.config import RobotConfig
from edge_runtime.metrics import EdgeMetrics
from edge_runtime.safety import Limiter, StopReason

log = logging.getLogger(__name__)

LinkFactory = Callable[[str, RobotConfig], CommandLink]
_STOP_RESEND_S = 0.1
STOPS_KEPT = 5
"""Recent stops kept for /status (`recent_stops`): enough to show what stopped a robot
that drives again, and what came just before; the metric counts all of them."""
RESET_RETRY_S = 5.0
"""How long after an operator's clear a reset is re-sent while the robot's signed status
still says e-stopped: a lost frame, or a rebooted receiver that refuses counters up to 2 s
past its stored one (docs/protocol.md, "State file"), must not leave the robot latched
against the operator's word; beyond it a new clear is needed."""


class RobotChannel:
    """Sends velocities (limited) and stops (with a reason) to one robot."""

    def __init__(
        self, rid: str, config: RobotConfig, factory: LinkFactory, metrics: EdgeMetrics
    ) -> None:
        self.rid = rid
        self._fields = {"robot": rid}
        """the structured log fields of this robot's events (nerfoot.logs)"""
        self.config = config
        self.limiter = Limiter(config.limits)
        self.metrics = metrics
        self._factory = factory
        self._pool = ThreadPoolExecutor(1, thread_name_prefix=f"link-{rid}")
        # a zenoh put never blocks (congestion control DROP): sent from the loop, saving a
        # thread hop per command; serial and CAN writes may block, so they get the thread
        self._inline = config.transport == "zenoh"
        self.link: CommandLink | None = None
        self.transport_ok = False
        self.last = (0.0, 0.0)
        self._last_t = time.monotonic()
        self.stop_reason: StopReason | None = StopReason.NOT_READY
        self.recent_stops: collections.deque[tuple[float, StopReason]] = collections.deque(
            maxlen=STOPS_KEPT
        )
        """(monotonic time, reason) of the latest stops started, oldest first"""
        self._stop_sent_t = 0.0
        self._retry_t = 0.0
        self._backoff = 0.5
        self.last_send_t = 0.0
        self.halted = False
        """set at shutdown: from then on only stops go out"""
        self.estopped = False
        """set while the robot's e-stop is latched: from then on only e-stops go out"""
        self._reset_until = 0.0
        self._reset_sent_t = 0.0
        self._beat_t = 0.0
        self.on_motion: Callable[[float, float, float], None] | None = None
        """told (send time, v, w) of every command that went out (0, 0 for stops)"""

    async def _call(self, fn: Callable[..., Any], *args: Any) -> Any:
        if self._inline:
            return fn(*args)
        return await self._in_thread(lambda: fn(*args))

    def _open(self) -> None:
        self.link = self._factory(self.rid, self.config)

    async def _in_thread(self, fn: Callable[[], Any]) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._pool, fn)

    async def _open_link(self) -> None:
        await self._in_thread(self._open)

    async def ensure_link(self, now: float) -> None:
        """Open (or reopen after an error) the link, with backoff between tries."""
        if self.transport_ok or now < self._retry_t:
            return
        if self.link is not None:
            await self._in_thread(self.link.close)
            self.link = None
        try:
            await self._open_link()
        except (DriverError, OSError) as exc:
            self._retry_t = now + self._backoff
            self._backoff = min(self._backoff * 2.0, 10.0)
            log.warning("robot %s: cannot open link: %s", self.rid, exc, extra=self._fields)
            return
        self.transport_ok = True
        self._backoff = 0.5
        log.info("robot %s: link open (%s)", self.rid, self.config.transport, extra=self._fields)

    async def _send(self, fn_name: str, *args: Any, force: bool = False) -> bool:
        link = self.link
        if link is None or not (self.transport_ok or force):
            return False
        if self.estopped and fn_name not in ("send_estop", "release"):
            log.error("robot %s: %s refused while e-stopped", self.rid, fn_name, extra=self._fields)
            return False
        try:
            await self._call(getattr(link, fn_name), *args)
        except (DriverError, OSError) as exc:
            if self.transport_ok:
                log.error("robot %s: send failed: %s", self.rid, exc, extra=self._fields)
            self.transport_ok = False
            return False
        self.transport_ok = True
        self.last_send_t = time.monotonic()
        self.metrics.commands.labels(self.rid, fn_name.removeprefix("send_")).inc()
        return True

    async def drive(self, v: float, w: float) -> tuple[float, float] | None:
        """Send (v, w) after the limits; returns what was sent, or None if it failed."""
        if self.halted or self.estopped:
            return None
        now = time.monotonic()
        cv, cw = self.limiter.apply(v, w, self.last, now - self._last_t)
        if not await self._send("send_velocity", cv, cw, self.config.validity_ms):
            return None
        if self.stop_reason is not None:
            log.info(
                "robot %s: driving again (was stopped: %s)",
                self.rid,
                self.stop_reason,
                extra={"robot": self.rid, "reason": self.stop_reason.value},
            )
        self.stop_reason = None
        self.last, self._last_t = (cv, cw), now
        self._moved(now, cv, cw)
        return cv, cw

    def _moved(self, t: float, v: float, w: float) -> None:
        if self.on_motion is not None:
            self.on_motion(t, v, w)

    async def stop(self, reason: StopReason, estop: bool = False) -> bool:
        """Send a stop (or an e-stop) for `reason`: at once when the reason is new, then
        re-sent at most every 100 ms while it lasts. Logged and counted once per stop.
        Returns whether a command went out now. While `estopped`, every stop is an e-stop."""
        if self.estopped:
            reason, estop = StopReason.ESTOP, True
        now = time.monotonic()
        new = reason != self.stop_reason
        if new:
            log.warning(
                "robot %s: STOP (%s)",
                self.rid,
                reason.value,
                extra={"robot": self.rid, "reason": reason.value},
            )
            self.metrics.stops.labels(self.rid, reason.value).inc()
            self.stop_reason = reason
            self.recent_stops.append((now, reason))
        elif now - self._stop_sent_t < _STOP_RESEND_S:
            return False  # sent moments ago and still valid
        # after a transport error the stop is still tried on the link that failed: a transient
        # fault then costs one stop, not a reconnect
        sent = await self._send(
            "send_estop" if estop else "send_stop", self.config.validity_ms, force=True
        )
        if sent:
            self._stop_sent_t = now
            self._moved(now, 0.0, 0.0)
        self.last, self._last_t = (0.0, 0.0), now
        return sent

    async def release(self) -> bool:
        """Hand the robot's lease over (a signed release; it moves nothing, so it goes out
        also while e-stopped). Returns whether it went out."""
        sent = await self._send("release", self.config.validity_ms, force=True)
        if sent:
            log.info("robot %s: lease released", self.rid, extra=self._fields)
        return sent

    async def heartbeat(self, period_s: float) -> None:
        """A signed heartbeat at most every `period_s`: what a gateway on standby sends, so
        the robot acknowledges its link before it ever takes over."""
        now = time.monotonic()
        if now - self._beat_t >= period_s and await self._send(
            "send_heartbeat", self.config.validity_ms, force=True
        ):
            self._beat_t = now

    def adopt(self, v: float, w: float) -> None:
        """Take (v, w), what the robot reports applying, as the last command: on taking
        over from another gateway, whose commands the limiter and planner never saw."""
        self.last, self._last_t = (v, w), time.monotonic()

    async def release_estop(self, then: StopReason) -> bool:
        """After an operator cleared the e-stop: a signed reset, the only command that
        releases the robot's latch. The reset moves nothing; stops for `then` follow until
        the supervisor and planner allow motion. Returns whether the reset went out."""
        self.estopped = False
        self.stop_reason = then
        self._reset_until = time.monotonic() + RESET_RETRY_S
        return await self._send_reset()

    async def retry_reset(self, robot_estopped: bool) -> None:
        """Re-send the operator's reset (at most every 100 ms) while the robot still reports
        an e-stop, for RESET_RETRY_S after the clear; nothing otherwise."""
        now = time.monotonic()
        if self.estopped or not robot_estopped or now >= self._reset_until:
            return
        if now - self._reset_sent_t >= _STOP_RESEND_S:
            await self._send_reset()

    async def _send_reset(self) -> bool:
        sent = await self._send("send_reset", self.config.validity_ms, force=True)
        if sent:
            self._reset_sent_t = time.monotonic()
            self._moved(self._reset_sent_t, 0.0, 0.0)
        return sent

    async def close(self) -> None:
        """Close the link and its thread."""
        if self.link is not None:
            await self._in_thread(self.link.close)
            self.link = None
        self.transport_ok = False
        self._pool.shutdown(wait=False)
