"""Signed operator messages: goals, e-stop requests and bundle reloads from people, to the
gateway, on zenoh.

The same framing discipline as robot commands (drivers/wire.py), little-endian:

    version u8 | kind u8 | id_len u8 | robot id | session u32 | seq u64 | t_us u64 |
    payload_len u32 | payload | tag: HMAC-SHA256 truncated to 128 bits

under an operator key (32 bytes, a key file like a robot's) with its own domain string
`nerfoot/operator/1`, so that no robot command passes as an operator message or back, even
under the same key. `seq` comes from a `SendCounter` (wall-clock microseconds, strictly
increasing), `t_us` is the sender's wall clock when it signed. A receiver accepts a message
only when its counter exceeds the last one it accepted (kept across restarts by
`OperatorCounters`) and both clocks are within `MAX_SKEW_S` of its own wall clock, so a
withheld message cannot be released later. Several operator machines may share one key:
their counters are all wall-clock microseconds, so they interleave as long as the machines'
clocks agree better than the time between their messages (people are that slow). Decoding
never raises on bad input: it returns a `Rejection` with one of the reasons of
drivers.codec or below.
"""

from __future__ import annotations

import enum
import json
import logging
import math
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers import auth
from drivers.codec import BAD_TAG, MALFORMED, REPLAY, STALE, WRONG_ROBOT, Rejection
from drivers.counter import SendCounter
from drivers.errors import CommandError, ConfigError
from drivers.state import read_state, write_state
from drivers.transport import check_robot_id
from drivers.wire import ID_MAX

log = logging.getLogger(__name__)

VERSION = 1
DOMAIN = b"nerfoot/operator/1"
TAG_SIZE = 16
MAX_PAYLOAD = 64 * 1024
"""Bytes of payload accepted: a goal of the largest allowed waypoint count fits many times."""
MAX_SKEW_S = 5.0
"""How far (s) a message's counter and signing time may be from the receiver's wall clock.
NTP keeps hosts on one site within well under 0.1 s of each other (RFC 5905); 5 s adds
room for a slow operator laptop and zenoh delivering after a short reconnect, and bounds
how long a message someone withheld stays usable."""

PLAIN_ESTOP = b"stop"
"""What tools put on `nerfoot/<robot>/estop` to stop a robot without a key: any payload
that is not a verified clear latches (stopping is always allowed)."""

TOO_LARGE = "too_large"
NOT_FINITE = "not_finite"

_LEAD = struct.Struct("<BBB")
_FIXED = struct.Struct("<IQQI")
_MIN_FRAME = _LEAD.size + 1 + _FIXED.size + TAG_SIZE
MAX_FRAME = _LEAD.size + ID_MAX + _FIXED.size + MAX_PAYLOAD + TAG_SIZE


def reload_key_expr(gateway_id: str) -> str:
    """The zenoh key of a gateway's reload queryable (`zenoh.gateway_id` in its config)."""
    return f"nerfoot/gateway/{check_robot_id(gateway_id)}/reload"


def request_reload(
    session: Any, key: bytes, gateway_id: str, timeout_s: float
) -> dict[str, Any] | None:
    """Ask gateway `gateway_id` to reload its bundle over an open zenoh `session` (a query
    carrying a reload frame signed with operator `key`); its JSON answer, or None when none
    came within `timeout_s`. An error reply is logged and waited past."""
    frame = OperatorSigner(key, gateway_id).sign(OperatorKind.RELOAD)
    for reply in session.get(reload_key_expr(gateway_id), payload=frame, timeout=timeout_s):
        if reply.ok is not None:
            answer: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
            return answer
        if reply.err is not None:
            log.error("gateway %s: %s", gateway_id, reply.err.payload.to_string())
    return None


class OperatorKind(enum.IntEnum):
    """What an operator message asks for."""

    GOAL = 1
    """drive to the goal in the JSON payload (edge_runtime/planner/goals.py)"""
    ESTOP = 2
    """latch an emergency stop (an unsigned request does the same: stopping is always allowed)"""
    CLEAR = 3
    """release the e-stop latch; only a verified, fresh one does"""
    RELOAD = 4
    """load, verify and swap in the bundle at the gateway's `bundle.path`; the frame's id
    field holds the gateway's id (`zenoh.gateway_id`), not a robot's"""


@dataclass(frozen=True)
class OperatorMessage:
    """An operator message whose tag and freshness verified."""

    kind: OperatorKind
    robot_id: str
    session: int
    seq: int
    t: float
    """sender's wall clock when it signed, seconds since the epoch"""
    payload: bytes


def encode_frame(
    key: bytes,
    robot_id: str,
    kind: OperatorKind,
    *,
    session: int,
    seq: int,
    t_us: int,
    payload: bytes,
) -> bytes:
    """One signed operator frame with exactly these fields (OperatorSigner picks them)."""
    if len(payload) > MAX_PAYLOAD:
        raise CommandError(f"operator payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    rid = check_robot_id(robot_id).encode("ascii")
    body = (
        _LEAD.pack(VERSION, kind, len(rid))
        + rid
        + _FIXED.pack(session, seq, t_us, len(payload))
        + payload
    )
    return body + auth.tag(key, DOMAIN, body, TAG_SIZE)


class OperatorSigner:
    """Signs operator messages for one robot; its counter strictly increases."""

    def __init__(self, key: bytes, robot_id: str) -> None:
        self._key = key
        self._robot_id = check_robot_id(robot_id)
        self._counter = SendCounter()

    def sign(self, kind: OperatorKind, payload: bytes = b"") -> bytes:
        """A frame of `kind` carrying `payload`, with the next counter value."""
        seq = self._counter.next()
        return encode_frame(
            self._key,
            self._robot_id,
            kind,
            session=self._counter.session,
            seq=seq,
            t_us=time.time_ns() // 1000,
            payload=payload,
        )

    def sign_goal(self, goal: Any) -> bytes:
        """A goal frame carrying `goal` as JSON; CommandError if it holds NaN or infinity."""
        try:
            payload = json.dumps(goal, allow_nan=False, separators=(",", ":")).encode("utf-8")
        except ValueError as exc:
            raise CommandError(f"goal cannot be sent: {exc}") from None
        return self.sign(OperatorKind.GOAL, payload)


def peek_kind(frame: bytes) -> OperatorKind | None:
    """The kind a frame claims, unauthenticated (None when it is no operator frame): lets a
    receiver route a message before it spends time verifying it."""
    if len(frame) < _LEAD.size or frame[0] != VERSION:
        return None
    try:
        return OperatorKind(frame[1])
    except ValueError:
        return None


class OperatorVerifier:
    """Authenticates operator frames for one robot under the operator key."""

    def __init__(self, key: bytes, robot_id: str, max_skew_s: float = MAX_SKEW_S) -> None:
        self._key = key
        self._robot = check_robot_id(robot_id).encode("ascii")
        self._max_skew_s = max_skew_s

    def decode(
        self, frame: bytes, accept: frozenset[OperatorKind], last_seq: int, wall: float
    ) -> OperatorMessage | Rejection:
        """Check size, layout, robot id, tag, clocks (against `wall`, the receiver's wall
        clock in s) and the counter (must exceed `last_seq`), in that order; changes nothing."""
        if len(frame) > MAX_FRAME:
            return Rejection(TOO_LARGE, f"{len(frame)} bytes")
        if len(frame) < _MIN_FRAME:
            return Rejection(MALFORMED, f"length {len(frame)}")
        version, kind_byte, id_len = _LEAD.unpack_from(frame)
        if version != VERSION:
            return Rejection(MALFORMED, f"version {version}")
        if kind_byte not in {k.value for k in accept}:
            return Rejection(MALFORMED, f"kind {kind_byte}")
        if not 1 <= id_len <= ID_MAX or len(frame) < _LEAD.size + id_len + _FIXED.size + TAG_SIZE:
            return Rejection(MALFORMED, f"robot id length {id_len}")
        session, seq, t_us, size = _FIXED.unpack_from(frame, _LEAD.size + id_len)
        if size > MAX_PAYLOAD:
            return Rejection(TOO_LARGE, f"payload {size} bytes")
        if len(frame) != _LEAD.size + id_len + _FIXED.size + size + TAG_SIZE:
            return Rejection(MALFORMED, f"length {len(frame)} for a {size}-byte payload")
        if frame[_LEAD.size : _LEAD.size + id_len] != self._robot:
            return Rejection(WRONG_ROBOT)
        body, received = frame[:-TAG_SIZE], frame[-TAG_SIZE:]
        if not auth.check(self._key, DOMAIN, body, received):
            return Rejection(BAD_TAG)
        skew = max(abs(seq / 1e6 - wall), abs(t_us / 1e6 - wall))
        if skew > self._max_skew_s:
            return Rejection(STALE, f"{skew:.1f} s from this clock")
        if seq <= last_seq:
            return Rejection(REPLAY, f"counter {seq} <= {last_seq}")
        return OperatorMessage(
            OperatorKind(kind_byte),
            self._robot.decode("ascii"),
            session,
            seq,
            t_us / 1e6,
            body[len(body) - size :],
        )


class _NotFiniteError(ValueError):
    pass


def _refuse_constant(name: str) -> Any:
    raise _NotFiniteError(name)


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _NotFiniteError(text)
    return value


def parse_json(payload: bytes) -> Any | Rejection:
    """The JSON value in `payload`, or a Rejection: `not_finite` for NaN, Infinity or a
    number too large for a float, `malformed` for anything that is not JSON (or nests too
    deep to parse). Never raises."""
    if len(payload) > MAX_PAYLOAD:
        return Rejection(TOO_LARGE, f"{len(payload)} bytes")
    try:
        return json.loads(
            payload.decode("utf-8"), parse_constant=_refuse_constant, parse_float=_finite_float
        )
    except _NotFiniteError as exc:
        return Rejection(NOT_FINITE, str(exc))
    except (ValueError, RecursionError) as exc:
        return Rejection(MALFORMED, f"not JSON: {type(exc).__name__}")


class OperatorCounters:
    """The last accepted operator counter per robot, in a state file that survives restarts,
    so a restarted receiver never accepts a message it accepted before."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lock = threading.Lock()
        data = read_state(path)
        last = data.get("last_seq", {})
        if not isinstance(last, dict) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in last.values()
        ):
            raise ConfigError(f"{path}: last_seq: must map robot ids to counters (integers >= 0)")
        self._last: dict[str, int] = dict(last)

    def last(self, robot_id: str) -> int:
        """The last accepted counter of `robot_id` (0 when none was)."""
        with self._lock:
            return self._last.get(robot_id, 0)

    def commit(self, robot_id: str, seq: int) -> None:
        """Record `seq` as accepted, durably (the file is written before this returns)."""
        with self._lock:
            self._last[robot_id] = max(seq, self._last.get(robot_id, 0))
            write_state(self.path, {"last_seq": dict(self._last)})
