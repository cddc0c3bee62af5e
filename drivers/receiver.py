"""The robot end of a link: verify, enforce the watchdog, clamp, hand setpoints to an output.

The transport's thread authenticates each unit and queues the outcome in a bounded inbox
(drivers/inbox.py: junk has its own room and never pushes out an authentic frame); all the
rest happens on one worker thread, whose wait on the inbox is the watchdog deadline. Any
exception on the worker applies a stop, is logged and counted, and the loop goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

from drivers.closing import Closing
from drivers.codec import INTERNAL, LEASE_HELD, MALFORMED, NOT_HOLDER, Authentic, Rejection
from drivers.counter import SendCounter
from drivers.errors import ConfigError, TransportError
from drivers.freshness import Freshness
from drivers.inbox import Inbox
from drivers.keys import KEY_SIZE
from drivers.messages import Command, Kind, Limits, RobotState, RobotStatus
from drivers.receiver_state import ReceiverState, load_receiver_state, save_receiver_state
from drivers.transport import Role, check_robot_id, transport_class

log = logging.getLogger(__name__)

PERSIST_PERIOD_US = 1_000_000  # the counter is stored each time it runs this far (1 s)
# a restored counter floor: the stored value plus one period (what may have been acted on
# after the last write) plus one more as margin; a live gateway's counter (its wall clock)
# is past it by the time a rebooted robot listens again
REPLAY_MARGIN_US = 2 * PERSIST_PERIOD_US


@dataclass(frozen=True)
class Setpoint:
    """What the receiver told the actuators: velocities, when (robot monotonic s) and why.

    `reason` is command, watchdog, estop, stop or reset; `seq` the command's counter and
    `session` its sender's session (0 if none: a stop of the receiver's own).
    """

    t: float
    v: float
    w: float
    reason: str
    seq: int = 0
    session: int = 0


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
    """Counters of one receiver.

    `failures` counts exceptions outside message handling (a bug; each applied a stop),
    `dropped_junk` rejections and `dropped_authentic` authentic frames the full inbox
    dropped (drivers/inbox.py).
    """

    accepted: int = 0
    applied: int = 0
    watchdog_stops: int = 0
    lease_grants: int = 0
    lease_releases: int = 0
    lease_expiries: int = 0
    ignored_estopped: int = 0
    status_sent: int = 0
    failures: int = 0
    dropped_junk: int = 0
    dropped_authentic: int = 0
    rejected: Counter[str] = field(default_factory=Counter)


class Receiver(Closing):
    """Receives commands for `robot_id` and drives `output`, stopping on its own when it must.

    A velocity command holds until its validity window ends or `timeout_s` passes without a
    newer valid command, whichever is first; then the receiver applies a stop (reason
    watchdog). An emergency stop latches (ISO 13850): velocity commands are ignored and
    counted, a stop leaves the latch as it is, and only a reset releases it; a reset moves
    nothing (the robot stays stopped until a new velocity command). Commands are clamped to
    `limits`. Status replies go back every `status_period_s`.

    Only the lease holder moves the robot (docs/protocol.md, "Lease"): a signed claim is
    granted when no session holds the lease, when the holder released it, or when the
    holder sent no valid frame for `lease_s`; velocity commands of any other session are
    refused (`not_holder`). Stops, e-stops, resets and heartbeats are taken from every
    authentic session: stopping is always allowed. So several gateways may watch one robot
    and exactly one commands it, whatever they believe of each other.

    With `state_path`, the replay counter and the latch survive a crash or reboot
    (drivers/receiver_state.py; docs/protocol.md, "Receiver state"): a corrupt or unreadable
    file is a ConfigError naming it. With synchronised clocks, `max_clock_skew_s` also
    refuses messages whose counter is that far from the robot's wall clock. Call `start`
    (or use `with`).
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
        state_path: Path | None = None,
        lease_s: float = 1.0,
    ) -> None:
        check_robot_id(robot_id)
        if len(key) != KEY_SIZE:
            raise ConfigError(f"key: must be {KEY_SIZE} bytes, got {len(key)}")
        if not 0.0 < timeout_s <= 10.0:
            raise ConfigError(f"timeout_s: must be in (0, 10], got {timeout_s}")
        if not 0.0 < status_period_s <= 10.0:
            raise ConfigError(f"status_period_s: must be in (0, 10], got {status_period_s}")
        if not 0.0 < lease_s <= 60.0:
            raise ConfigError(f"lease_s: must be in (0, 60], got {lease_s}")
        if max_clock_skew_s is not None and not max_clock_skew_s > 0.0:
            raise ConfigError(f"max_clock_skew_s: must be > 0, got {max_clock_skew_s}")
        stored = ReceiverState()
        if state_path is not None:
            stored = load_receiver_state(state_path, robot_id)
            try:  # written back at once: a folder that cannot take it fails here, not mid-run
                save_receiver_state(state_path, robot_id, stored)
            except OSError as exc:
                raise ConfigError(
                    f"{state_path}: cannot write state file: {exc.strerror}"
                ) from None
        self.robot_id = robot_id
        self.limits = limits or Limits()
        self.timeout_s = timeout_s
        self.lease_s = lease_s
        self.stats = ReceiverStats()
        self._estopped = stored.estopped
        self.setpoint = Setpoint(time.monotonic(), 0.0, 0.0, "estop" if self._estopped else "stop")
        self._output = (
            output
            if isinstance(output, ActuatorOutput) or output is None
            else CallbackOutput(output)
        )
        self._on_reject = on_reject
        self._status_period = status_period_s
        self._state_path = state_path
        self._stored_seq = stored.last_seq
        self._stored_session: int | None = None  # the session _store_counter last stored
        self._latch_unsaved = False
        self._output_failed = False
        floor = 0 if stored.last_seq is None else stored.last_seq + REPLAY_MARGIN_US
        self._freshness = Freshness(max_clock_skew_s, floor=floor, per_session=True)
        self._holder: int | None = None
        self._holder_t = 0.0  # when the holder's last valid frame arrived (monotonic s)
        self._transport = transport_class(transport)(robot_id, Role.ROBOT, options or {})
        self._codec = self._transport.codec(key)
        self._counter = SendCounter()
        self._inbox: Inbox[Authentic, Rejection] = Inbox()
        self._expiry: float | None = None
        self._next_status = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"receiver-{robot_id}", daemon=True)
        self._started = False
        if self._estopped:
            log.warning(
                "%s starts e-stopped (%s): only a signed reset releases it", robot_id, state_path
            )

    def start(self) -> Self:
        """Open the transport and start the worker thread (a failed open starts nothing)."""
        if not self._started:
            try:
                self._transport.open(self._receive)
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

    @property
    def estopped(self) -> bool:
        """Whether the emergency stop is latched."""
        return self._estopped

    @property
    def holder(self) -> int | None:
        """The session that holds the lease (None: nobody; an expired lease counts as none
        from the next message or tick on)."""
        return self._holder

    def close(self) -> None:
        """Stop the worker, apply a final stop and close the transport; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._started:
            self._thread.join(timeout=2.0)
            self._fail_safe(time.monotonic(), "stop")
            try:
                self._save_latch()
            except OSError:
                log.exception("%s: e-stop latch not stored on close", self.robot_id)
        self._transport.close()

    def __enter__(self) -> Self:
        return self.start()

    # -- transport thread

    def _receive(self, unit: Any) -> None:
        # authenticate here, on the transport's thread, so junk never reaches the worker's
        # authentic room (drivers/inbox.py). The codec only reads the worker's freshness
        # state (CAN: the last counter, to rebuild bits not sent); a read that races a commit
        # rebuilds a wrong counter, which fails the tag: refused, never accepted.
        try:
            decoded = self._codec.decode(unit, self._freshness)
        except Exception:
            log.exception("decoder for %s failed on a unit", self.robot_id)
            decoded = Rejection(INTERNAL, "decoder failed")
        if decoded is None:
            return
        if isinstance(decoded, Rejection):
            self._inbox.put_junk(decoded)
        else:
            self._inbox.put_authentic(decoded)

    # -- worker thread

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._step()
            except Exception:
                # a bug must never kill the watchdog: log it, stop the robot, carry on
                log.exception("receiver for %s failed; stopping the robot", self.robot_id)
                self.stats.failures += 1
                self._fail_safe(time.monotonic(), "watchdog")

    def _step(self) -> None:
        now = time.monotonic()
        deadline = min(self._next_status, self._expiry or self._next_status, now + 0.1)
        item = self._inbox.get(max(0.0, deadline - now))
        now = time.monotonic()
        if item is not None:
            try:
                self._handle(item, now)
            except Exception:
                log.exception("receiver for %s failed on a message; stopping", self.robot_id)
                self.stats.rejected[INTERNAL] += 1
                self._fail_safe(now, "watchdog")
        self._tick(time.monotonic())

    def _handle(self, item: Authentic | Rejection, now: float) -> None:
        if isinstance(item, Authentic):
            self._act(item, now)
            return
        self._reject(now, item.reason, item.detail)
        if item.reason == INTERNAL:
            self._fail_safe(now, "watchdog")

    def _act(self, decoded: Authentic, now: float) -> None:
        command = decoded.message
        if not isinstance(command, Command):
            self._reject(now, MALFORMED, "status sent to a robot")
            return
        validity = min(decoded.validity_ms, self.limits.validity_ms_max)
        verdict = self._freshness.check(
            decoded.session, decoded.seq, validity, now, wall=time.time()
        )
        if verdict.reason is not None:
            self._reject(now, verdict.reason, f"age {verdict.age_s * 1000:.1f} ms")
            return
        # verified and fresh. What a replay could misuse (motion, a release) is stored
        # before it acts; a stop acts first, so a failing disk never delays or blocks one
        stored_first = command.kind in (Kind.VELOCITY, Kind.RESET)
        if stored_first:
            self._store_counter(verdict.session, verdict.seq)
        self._freshness.commit(verdict)
        self.stats.accepted += 1
        if verdict.session == self._lease_holder(now):
            self._holder_t = now  # every valid frame of the holder renews its lease
        self._dispatch(command, validity, verdict.age_s, now)
        if not stored_first:
            self._store_counter(verdict.session, verdict.seq)

    def _dispatch(self, command: Command, validity: int, age_s: float, now: float) -> None:
        if command.kind is Kind.VELOCITY:
            if command.session != self._holder:
                self._reject(now, NOT_HOLDER, f"session {command.session:08x}")
                return
            if self._estopped:
                self.stats.ignored_estopped += 1
                return
            v, w = self.limits.clamp(command.v, command.w)
            self._expiry = min(now + self.timeout_s, now + validity / 1000.0 - age_s)
            self._apply(now, v, w, "command", command.seq, session=command.session)
        elif command.kind is Kind.STOP:
            self._expiry = None  # a latched e-stop stays latched: only a reset releases it
            self._apply(now, 0.0, 0.0, "stop", command.seq, session=command.session)
        elif command.kind is Kind.ESTOP:
            self._latch(now, command)
        elif command.kind is Kind.RESET:
            self._reset(now, command)
        elif command.kind is Kind.CLAIM:
            self._claim(now, command.session)
        elif command.kind is Kind.RELEASE and command.session == self._holder:
            self._holder = None
            self.stats.lease_releases += 1
            self._next_status = now  # the others learn at once that it is free
            log.info("%s: lease released by %08x", self.robot_id, command.session)

    def _lease_holder(self, now: float) -> int | None:
        """The lease holder now, after expiring a lease whose holder fell silent."""
        if self._holder is not None and now - self._holder_t > self.lease_s:
            log.warning(
                "%s: lease of %08x expired (no valid frame for %.0f ms)",
                self.robot_id,
                self._holder,
                (now - self._holder_t) * 1000.0,
            )
            self._holder = None
            self.stats.lease_expiries += 1
            self._next_status = now
        return self._holder

    def _claim(self, now: float, session: int) -> None:
        holder = self._holder
        if holder is not None and holder != session:
            self._reject(now, LEASE_HELD, f"session {session:08x}, held by {holder:08x}")
            return
        if holder is None:
            self._holder, self._holder_t = session, now
            self.stats.lease_grants += 1
            self._next_status = now
            log.info("%s: lease granted to %08x", self.robot_id, session)

    def _latch(self, now: float, command: Command) -> None:
        self._expiry = None
        self._next_status = now  # tell the gateway at once
        if not self._estopped:
            self._estopped = self._latch_unsaved = True
        try:
            self._apply(now, 0.0, 0.0, "estop", command.seq, session=command.session)
        finally:
            self._save_latch()

    def _reset(self, now: float, command: Command) -> None:
        if self._estopped:
            # stored released before it is released: a failed write leaves the robot latched
            self._save(command.seq, estopped=False)
            self._estopped = self._latch_unsaved = False
            log.info("%s: emergency stop released by a signed reset", self.robot_id)
        self._expiry = None
        self._next_status = now
        self._apply(now, 0.0, 0.0, "reset", command.seq, session=command.session)

    def _tick(self, now: float) -> None:
        if self._output_failed:
            self._fail_safe(now, "watchdog")
        self._lease_holder(now)
        if self._expiry is not None and now >= self._expiry:
            self._expiry = None
            self.stats.watchdog_stops += 1
            self._apply(now, 0.0, 0.0, "watchdog", 0)
        self.stats.dropped_junk = self._inbox.dropped_junk
        self.stats.dropped_authentic = self._inbox.dropped_authentic
        if now >= self._next_status:
            self._next_status = now + self._status_period
            self._send_status(now)
        self._save_latch()  # retried here until a write succeeds

    def _fail_safe(self, now: float, reason: str) -> None:
        """Stop the robot after a failure; never raises (an output that fails is logged and
        retried on every tick until it takes the stop)."""
        self._expiry = None
        if not (self.setpoint.v or self.setpoint.w or self._output_failed):
            return
        try:
            self._apply(now, 0.0, 0.0, reason, 0)
        except Exception:
            log.exception("actuator output of %s failed to stop", self.robot_id)

    def _apply(
        self, now: float, v: float, w: float, reason: str, seq: int, *, session: int = 0
    ) -> None:
        self.setpoint = Setpoint(now, v, w, reason, seq, session)
        self.stats.applied += 1
        if self._output is not None:
            self._output_failed = True
            self._output.apply(self.setpoint)
            self._output_failed = False

    def _store_counter(self, session: int, seq: int) -> None:
        # MAVLink 2's rule, tighter: for the first command of a session, and whenever the
        # counter has run PERSIST_PERIOD_US past the stored value. So no motion or release
        # acted on lies more than that above what is stored (REPLAY_MARGIN_US covers it).
        # The write (one fsync: milliseconds on flash) runs here on the worker; that delay,
        # once a second, is the price of never moving on an unstored counter.
        stored = self._stored_seq
        if (
            session == self._stored_session
            and stored is not None
            and seq <= stored + PERSIST_PERIOD_US
        ):
            return
        self._save(seq, estopped=self._estopped)
        self._stored_session = session

    def _save_latch(self) -> None:
        if self._latch_unsaved:
            self._save(self._freshness.last_seq, estopped=self._estopped)
            self._latch_unsaved = False

    def _save(self, seq: int | None, *, estopped: bool) -> None:
        if self._state_path is None:
            return
        save_receiver_state(self._state_path, self.robot_id, ReceiverState(seq, estopped))
        self._stored_seq = seq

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
        holder = self._holder
        acked = self._freshness.last_seq if holder is None else self._freshness.last_of(holder)
        status = RobotStatus(
            state,
            self.setpoint.v,
            self.setpoint.w,
            acked or 0,
            sum(self.stats.rejected.values()) + self.stats.dropped_junk,
            self._counter.next(),
            now,
            self._counter.session,
            holder or 0,
        )
        try:
            self._transport.write(self._codec.encode(status))
            self.stats.status_sent += 1
        except TransportError as exc:
            log.debug("status not sent: %s", exc)
