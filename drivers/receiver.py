"""The robot end of a link: verify, enforce the watchdog, clamp, hand setpoints to an output.

Everything happens on one worker thread: the transport only queues received units, so no
callback ever blocks and the watchdog deadline is the queue's wait timeout.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Self

from drivers.closing import Closing
from drivers.codec import INTERNAL, MALFORMED, Authentic, Rejection
from drivers.counter import SendCounter
from drivers.errors import ConfigError, TransportError
from drivers.freshness import Freshness
from drivers.keys import KEY_SIZE
from drivers.messages import Command, Kind, Limits, RobotState, RobotStatus
from drivers.transport import Role, check_robot_id, transport_class

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Setpoint:
    """What the receiver told the actuators: velocities, when (robot monotonic s) and why.

    `reason` is command, watchdog, estop or stop; `seq` the command's counter (0 if none).
    """

    t: float
    v: float
    w: float
    reason: str
    seq: int = 0


@dataclass(frozen=True)
class Rejected:
    """A received unit the receiver refused, when (robot monotonic s) and why."""

    t: float
    reason: str
    detail: str = ""


class ActuatorOutput(ABC):
    """Where setpoints go: motor drivers, a simulator, a log. `apply` must return quickly."""

    @abstractmethod
    def apply(self, setpoint: Setpoint) -> None:
        """Drive the actuators to `setpoint`."""


class CallbackOutput(ActuatorOutput):
    """An ActuatorOutput that calls a function."""

    def __init__(self, fn: Callable[[Setpoint], None]) -> None:
        self._fn = fn

    def apply(self, setpoint: Setpoint) -> None:
        """Call the function."""
        self._fn(setpoint)


@dataclass
class ReceiverStats:
    """Counters of one receiver."""

    accepted: int = 0
    applied: int = 0
    watchdog_stops: int = 0
    ignored_estopped: int = 0
    status_sent: int = 0
    rejected: Counter[str] = field(default_factory=Counter)


class Receiver(Closing):
    """Receives commands for `robot_id` and drives `output`, stopping on its own when it must.

    A velocity command holds until its validity window ends or `timeout_s` passes without a
    newer valid command, whichever is first; then the receiver applies a stop (reason
    watchdog). An emergency stop latches until a stop command. Commands are clamped to
    `limits`. Status replies go back every `status_period_s`. With synchronised clocks,
    `max_clock_skew_s` also refuses messages whose counter is that far from the robot's wall
    clock (closing the replay window after a robot restart). Call `start` (or use `with`).
    """

    def __init__(
        self,
        transport: str,
        robot_id: str,
        key: bytes,
        *,
        options: Mapping[str, Any] | None = None,
        limits: Limits | None = None,
        timeout_s: float = 0.3,
        output: ActuatorOutput | Callable[[Setpoint], None] | None = None,
        on_reject: Callable[[Rejected], None] | None = None,
        status_period_s: float = 0.1,
        max_clock_skew_s: float | None = None,
    ) -> None:
        check_robot_id(robot_id)
        if len(key) != KEY_SIZE:
            raise ConfigError(f"key: must be {KEY_SIZE} bytes, got {len(key)}")
        if not 0.0 < timeout_s <= 10.0:
            raise ConfigError(f"timeout_s: must be in (0, 10], got {timeout_s}")
        if not 0.0 < status_period_s <= 10.0:
            raise ConfigError(f"status_period_s: must be in (0, 10], got {status_period_s}")
        if max_clock_skew_s is not None and not max_clock_skew_s > 0.0:
            raise ConfigError(f"max_clock_skew_s: must be > 0, got {max_clock_skew_s}")
        self.robot_id = robot_id
        self.limits = limits or Limits()
        self.timeout_s = timeout_s
        self.stats = ReceiverStats()
        self.setpoint = Setpoint(time.monotonic(), 0.0, 0.0, "stop")
        self._output = (
            output
            if isinstance(output, ActuatorOutput) or output is None
            else CallbackOutput(output)
        )
        self._on_reject = on_reject
        self._status_period = status_period_s
        self._transport = transport_class(transport)(robot_id, Role.ROBOT, options or {})
        self._codec = self._transport.codec(key)
        self._freshness = Freshness(max_clock_skew_s)
        self._counter = SendCounter()
        self._units: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._expiry: float | None = None
        self._estopped = False
        self._next_status = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"receiver-{robot_id}", daemon=True)
        self._started = False

    def start(self) -> Self:
        """Open the transport and start the worker thread (a failed open starts nothing)."""
        if not self._started:
            try:
                self._transport.open(self._units.put)
            except BaseException:
                self._transport.close()  # `codec` may already hold the bus (CAN)
                raise
            self._started = True
            self._thread.start()
        return self

    @property
    def connected(self) -> bool:
        """Whether the transport is up."""
        return self._transport.connected

    def close(self) -> None:
        """Stop the worker, apply a final stop and close the transport; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._started:
            self._thread.join(timeout=2.0)
            if self.setpoint.v or self.setpoint.w:
                self._apply(time.monotonic(), 0.0, 0.0, "stop", 0)
        self._transport.close()

    def __enter__(self) -> Self:
        return self.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            deadline = min(self._next_status, self._expiry or self._next_status, now + 0.1)
            try:
                unit = self._units.get(timeout=max(0.0, deadline - now))
            except queue.Empty:
                unit = None
            now = time.monotonic()
            try:
                if unit is not None:
                    self._handle(unit, now)
            except Exception:
                # a bug must never kill the watchdog: count it, stop the robot, carry on
                log.exception("receiver for %s failed on a message; stopping", self.robot_id)
                self.stats.rejected[INTERNAL] += 1
                self._expiry = now
            self._tick(time.monotonic())

    def _handle(self, unit: Any, now: float) -> None:
        decoded = self._codec.decode(unit, self._freshness)
        if decoded is None:
            return
        if isinstance(decoded, Rejection):
            self._reject(now, decoded.reason, decoded.detail)
            return
        self._act(decoded, now)

    def _act(self, decoded: Authentic, now: float) -> None:
        command = decoded.message
        if not isinstance(command, Command):
            self._reject(now, MALFORMED, "status sent to a robot")
            return
        validity = min(decoded.validity_ms, self.limits.validity_ms_max)
        verdict = self._freshness.check(
            decoded.session, decoded.seq, decoded.t, validity, now, wall=time.time()
        )
        if verdict.reason is not None:
            self._reject(now, verdict.reason, f"age {verdict.age_s * 1000:.1f} ms")
            return
        # verified and fresh: only now does anything change
        self._freshness.commit(verdict)
        self.stats.accepted += 1
        if command.kind is Kind.VELOCITY:
            if self._estopped:
                self.stats.ignored_estopped += 1
                return
            v, w = self.limits.clamp(command.v, command.w)
            self._expiry = min(now + self.timeout_s, now + validity / 1000.0 - verdict.age_s)
            self._apply(now, v, w, "command", command.seq)
        elif command.kind is Kind.STOP:
            self._estopped = False
            self._expiry = None
            self._apply(now, 0.0, 0.0, "stop", command.seq)
        elif command.kind is Kind.ESTOP:
            self._estopped = True
            self._expiry = None
            self._apply(now, 0.0, 0.0, "estop", command.seq)
            self._next_status = now  # tell the gateway at once

    def _tick(self, now: float) -> None:
        if self._expiry is not None and now >= self._expiry:
            self._expiry = None
            self.stats.watchdog_stops += 1
            self._apply(now, 0.0, 0.0, "watchdog", 0)
        if now >= self._next_status:
            self._next_status = now + self._status_period
            self._send_status(now)

    def _apply(self, now: float, v: float, w: float, reason: str, seq: int) -> None:
        self.setpoint = Setpoint(now, v, w, reason, seq)
        self.stats.applied += 1
        if self._output is not None:
            try:
                self._output.apply(self.setpoint)
            except Exception:
                log.exception("actuator output failed on %s", self.setpoint)

    def _reject(self, now: float, reason: str, detail: str) -> None:
        self.stats.rejected[reason] += 1
        log.debug("rejected a message for %s: %s %s", self.robot_id, reason, detail)
        if self._on_reject is not None:
            self._on_reject(Rejected(now, reason, detail))

    def _send_status(self, now: float) -> None:
        state = (
            RobotState.ESTOPPED
            if self._estopped
            else RobotState.MOVING
            if (self.setpoint.v or self.setpoint.w)
            else RobotState.STOPPED
        )
        status = RobotStatus(
            state,
            self.setpoint.v,
            self.setpoint.w,
            self._freshness.last_seq or 0,
            sum(self.stats.rejected.values()),
            self._counter.next(),
            now,
            self._counter.session,
        )
        try:
            self._transport.write(self._codec.encode(status))
            self.stats.status_sent += 1
        except TransportError as exc:
            log.debug("status not sent: %s", exc)
