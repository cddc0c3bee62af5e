"""The gateway end of a drive-by-wire link: validate, clamp, sign, log once, then move bytes."""

from __future__ import annotations

import bisect
import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from drivers.closing import Closing
from drivers.codec import MALFORMED, Authentic, Rejection
from drivers.counter import SendCounter
from drivers.errors import CommandError, ConfigError, TransportError
from drivers.freshness import Freshness
from drivers.keys import KEY_SIZE
from drivers.messages import Command, Kind, Limits, RobotStatus
from drivers.transport import Role, Transport, check_robot_id, transport_class

log = logging.getLogger(__name__)

DEFAULT_VALIDITY_MS = 200
CLAIM_RETRY_S = 0.1
"""How often a velocity is preceded by a claim while the robot's status does not show this
link holding the lease: the receiver's status period, so a lost claim costs one period."""
HELD_STATUS_S = 0.5
"""How recent a status must be to vouch that this link holds the lease: five status
periods; an older one (a robot restarted, a status lost) is no proof, and a claim follows."""
_SENT_KEPT = 1024  # (seq, send time) pairs kept to match acknowledgements: > 10 s at 100 Hz


@dataclass
class LinkStats:
    """Counters of one link, for the daemon's metrics."""

    sent: int = 0
    clamped: int = 0
    send_errors: int = 0
    status_received: int = 0
    rejected: Counter[str] = field(default_factory=Counter)


class CommandLink(Closing):
    """Sends signed commands to one robot over one transport and keeps its latest status.

    The public send methods do everything once (validate, clamp to `limits`, number, sign,
    log) and return the command actually sent; the transport only moves the bytes. A context
    manager; `close` is idempotent.

    Only the robot's lease holder moves it (docs/protocol.md, "Lease"): `send_velocity`
    claims the lease first whenever the robot's latest status does not show this link
    holding it (at most every CLAIM_RETRY_S), so a sole gateway never thinks of leases;
    `release` hands it over.
    """

    def __init__(
        self, transport: Transport[Any], robot_id: str, key: bytes, limits: Limits
    ) -> None:
        self.robot_id = robot_id
        self.limits = limits
        self.stats = LinkStats()
        self._transport = transport
        self._codec = transport.codec(key)
        self._counter = SendCounter()
        # the robot's wall clock need not be right (a robot without a battery-backed clock
        # boots behind), and a delayed status only makes acknowledgements look older, which
        # unacked_s reports: so the offset of its status is learnt per robot session
        self._freshness = Freshness(across_sessions=False)
        self._status: RobotStatus | None = None
        self._status_t: float | None = None
        self._status_lock = threading.Lock()
        self._sent: deque[tuple[int, float]] = deque(maxlen=_SENT_KEPT)
        self._acked_index = -1  # position in _sent of the newest frame the robot acknowledged
        self._acked_any = False
        self._claim_t = -CLAIM_RETRY_S
        self._release_t = -1.0
        self._send_lock = threading.Lock()
        self._closed = False
        try:
            transport.open(self._on_unit)
        except BaseException:
            transport.close()  # `codec` may already hold the bus (CAN)
            raise

    def send_velocity(self, v: float, w: float, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Send a velocity command (m/s, rad/s), clamped to the limits; returns what was sent."""
        cv, cw = self.limits.clamp(v, w)
        if (cv, cw) != (v, w):
            self.stats.clamped += 1
            log.debug("clamped v=%.3f w=%.3f to v=%.3f w=%.3f", v, w, cv, cw)
        now = time.monotonic()
        if not self.holds_lease and now - self._claim_t >= CLAIM_RETRY_S:
            self.claim(validity_ms)
        return self._send(Kind.VELOCITY, cv, cw, validity_ms)

    def claim(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Ask for the robot's lease (granted when it is free, released or expired; a
        holder's claim renews it)."""
        self._claim_t = time.monotonic()
        return self._send(Kind.CLAIM, 0.0, 0.0, validity_ms)

    def release(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Give the lease back, so another gateway's claim is granted at once (a handover).
        The robot keeps the last setpoint only until its window or watchdog ends it."""
        self._release_t = time.monotonic()
        return self._send(Kind.RELEASE, 0.0, 0.0, validity_ms)

    @property
    def holder(self) -> int | None:
        """The session holding the robot's lease per its latest status (0: none; None: no
        status yet, or an encoding that does not report it, CAN)."""
        status = self.status
        return None if status is None else status.holder

    @property
    def session(self) -> int:
        """This link's own session id (what the robot's status names as the holder)."""
        return self._counter.session

    @property
    def holds_lease(self) -> bool:
        """Whether the robot's latest status, received after this link's last release and
        within HELD_STATUS_S, names this link's session as the lease holder."""
        with self._status_lock:
            status, t = self._status, self._status_t
        return (
            status is not None
            and t is not None
            and t > self._release_t
            and time.monotonic() - t <= HELD_STATUS_S
            and status.holder == self._counter.session
        )

    def send_stop(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Ask the robot to stop. A latched emergency stop stays latched: only `send_reset`
        releases it."""
        return self._send(Kind.STOP, 0.0, 0.0, validity_ms)

    def send_estop(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Emergency stop: the robot stops and latches (also across its reboots, with a state
        file); it ignores velocity commands, and a stop leaves the latch, until `send_reset`."""
        return self._send(Kind.ESTOP, 0.0, 0.0, validity_ms)

    def send_reset(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """Release a latched emergency stop (the only command that does); the robot stays
        stopped until a new velocity command."""
        return self._send(Kind.RESET, 0.0, 0.0, validity_ms)

    def send_heartbeat(self, validity_ms: int = DEFAULT_VALIDITY_MS) -> Command:
        """A signed keep-alive; it never extends motion, the robot only answers with status."""
        return self._send(Kind.HEARTBEAT, 0.0, 0.0, validity_ms)

    @property
    def connected(self) -> bool:
        """Whether the transport is up (not whether the robot answers: see `status`)."""
        return not self._closed and self._transport.connected

    @property
    def status(self) -> RobotStatus | None:
        """The latest authentic status reply from the robot, if any."""
        with self._status_lock:
            return self._status

    @property
    def status_t(self) -> float | None:
        """When (gateway monotonic s) the latest authentic status reply arrived."""
        with self._status_lock:
            return self._status_t

    @property
    def acknowledged(self) -> bool:
        """Whether the robot's signed status has acknowledged any frame of this link yet."""
        with self._status_lock:
            return self._acked_any

    @property
    def last_sent_seq(self) -> int:
        """The counter of the newest frame sent on this link (0: none yet)."""
        with self._status_lock:
            return self._sent[-1][0] if self._sent else 0

    def unacked_s(self, now: float) -> float:
        """How long the robot has left this link's frames unacknowledged: `now` minus the send
        time of the oldest frame newer than the last one its status acknowledged (0 when it
        acknowledged everything sent). A robot that rejects our frames, or a link that delays
        them, shows here within a status period; the status is signed, so no one else can
        acknowledge on the robot's behalf."""
        with self._status_lock:
            first = self._acked_index + 1
            if first >= len(self._sent):
                return 0.0
            return max(0.0, now - self._sent[first][1])

    def close(self) -> None:
        """Release the lease if this link ever claimed it (a clean shutdown hands over at
        once; a crash waits for the robot's lease to expire), then close the transport; safe
        to call more than once."""
        if self._closed:
            return
        if self._claim_t >= 0.0:
            try:
                self.release()
            except TransportError as exc:
                log.debug("lease of %s not released on close: %s", self.robot_id, exc)
        self._closed = True
        self._transport.close()
        log.debug("link to %s closed", self.robot_id)

    def _send(self, kind: Kind, v: float, w: float, validity_ms: int) -> Command:
        if not 1 <= validity_ms <= self.limits.validity_ms_max:
            raise CommandError(
                f"validity_ms must be in 1..{self.limits.validity_ms_max}, got {validity_ms}"
            )
        if self._closed:
            raise TransportError(f"link to {self.robot_id} is closed")
        with self._send_lock:
            command = Command(
                kind,
                v,
                w,
                self._counter.next(),
                time.monotonic(),
                validity_ms,
                self._counter.session,
            )
            units = self._codec.encode(command)
            try:
                self._transport.write(units)
            except TransportError:
                self.stats.send_errors += 1
                raise
            self.stats.sent += 1
            with self._status_lock:
                if len(self._sent) == self._sent.maxlen:
                    self._acked_index = max(-1, self._acked_index - 1)
                self._sent.append((command.seq, time.monotonic()))
        log.debug("sent %s to %s: %s", kind.name, self.robot_id, command)
        return command

    def _on_unit(self, unit: Any) -> None:
        # runs on the transport's thread: quick, never blocks
        decoded = self._codec.decode(unit, self._freshness)
        if decoded is None:
            return
        if isinstance(decoded, Rejection):
            self.stats.rejected[decoded.reason] += 1
            return
        self._take_status(decoded)

    def _take_status(self, decoded: Authentic) -> None:
        verdict = self._freshness.check(
            decoded.session, decoded.seq, decoded.validity_ms, time.monotonic()
        )
        if verdict.reason is not None or not isinstance(decoded.message, RobotStatus):
            self.stats.rejected[verdict.reason or MALFORMED] += 1
            return
        self._freshness.commit(verdict)
        with self._status_lock:
            self._status = decoded.message
            self._status_t = time.monotonic()
            seqs = [seq for seq, _ in self._sent]
            self._acked_index = max(
                self._acked_index, bisect.bisect_right(seqs, decoded.message.last_seq) - 1
            )
            self._acked_any = self._acked_any or self._acked_index >= 0
        self.stats.status_received += 1


def open_link(
    transport: str,
    robot_id: str,
    key: bytes,
    limits: Limits | None = None,
    options: Mapping[str, Any] | None = None,
) -> CommandLink:
    """Open the gateway end of a link to `robot_id` over the transport named `transport`.

    `options` are the backend's (zenoh: mode, connect, listen, config; serial: port;
    can: interface, channel, fd); they are validated and a bad one raises ConfigError.
    """
    check_robot_id(robot_id)
    if len(key) != KEY_SIZE:
        raise ConfigError(f"key: must be {KEY_SIZE} bytes, got {len(key)}")
    backend = transport_class(transport)(robot_id, Role.GATEWAY, options or {})
    return CommandLink(backend, robot_id, key, limits or Limits())
