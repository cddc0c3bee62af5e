"""The binary wire frame used on zenoh and serial (docs/protocol.md has the byte table).

    version u8 | kind u8 | id_len u8 | robot id | session u32 | seq u64 | t_us u64 |
    validity_ms u16 | payload (by kind) | tag: HMAC-SHA256 truncated to 128 bits

Little-endian. The tag covers every byte before it, prefixed by the domain `nerfoot/wire/2`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from drivers import auth
from drivers.codec import (
    BAD_TAG,
    MALFORMED,
    WRONG_ROBOT,
    Authentic,
    Codec,
    Message,
    Rejection,
)
from drivers.freshness import Freshness
from drivers.messages import Command, Kind, RobotState, RobotStatus

VERSION = 2  # 2: claim and release, the lease holder in the status
DOMAIN = b"nerfoot/wire/2"
TAG_SIZE = 16
ID_MAX = 32
STATUS_VALIDITY_MS = 1000  # how late a status reply may arrive and still be believed
U32_MAX = (1 << 32) - 1  # the status's rejected count saturates here
_LEAD = struct.Struct("<BBB")
_FIXED = struct.Struct("<IQQH")
_VELOCITY = struct.Struct("<ff")
_STATUS = struct.Struct("<BffQII")
PAYLOAD = {
    Kind.VELOCITY: _VELOCITY.size,
    Kind.STOP: 0,
    Kind.ESTOP: 0,
    Kind.HEARTBEAT: 0,
    Kind.STATUS: _STATUS.size,
    Kind.RESET: 0,
    Kind.CLAIM: 0,
    Kind.RELEASE: 0,
}
MIN_FRAME = _LEAD.size + 1 + _FIXED.size + TAG_SIZE
MAX_FRAME = _LEAD.size + ID_MAX + _FIXED.size + max(PAYLOAD.values()) + TAG_SIZE


class WireCodec(Codec[bytes]):
    """Wire frames for one robot under its key; `accept` is the kinds this end may receive."""

    def __init__(self, key: bytes, robot_id: str, accept: frozenset[Kind]) -> None:
        self._key = key
        self._robot = robot_id.encode("utf-8")
        self._accept = accept

    def encode(self, message: Message) -> Sequence[bytes]:
        """One signed frame."""
        if isinstance(message, Command):
            kind, validity = message.kind, message.validity_ms
            payload = _VELOCITY.pack(message.v, message.w) if message.kind is Kind.VELOCITY else b""
        else:
            kind, validity = Kind.STATUS, STATUS_VALIDITY_MS
            payload = _STATUS.pack(
                message.state,
                message.v,
                message.w,
                message.last_seq,
                min(message.rejected, U32_MAX),
                message.holder or 0,
            )
        body = (
            _LEAD.pack(VERSION, kind, len(self._robot))
            + self._robot
            + _FIXED.pack(message.session, message.seq, round(message.t * 1e6), validity)
            + payload
        )
        return [body + auth.tag(self._key, DOMAIN, body, TAG_SIZE)]

    def decode(self, unit: bytes, fresh: Freshness) -> Authentic | Rejection | None:
        """Authenticate one frame; the robot id is checked before the tag, state is never read."""
        if not MIN_FRAME <= len(unit) <= MAX_FRAME:
            return Rejection(MALFORMED, f"length {len(unit)}")
        version, kind_byte, id_len = _LEAD.unpack_from(unit)
        if version != VERSION:
            return Rejection(MALFORMED, f"version {version}")
        if kind_byte not in PAYLOAD or Kind(kind_byte) not in self._accept:
            return Rejection(MALFORMED, f"kind {kind_byte}")
        kind = Kind(kind_byte)
        expected = _LEAD.size + id_len + _FIXED.size + PAYLOAD[kind] + TAG_SIZE
        if not 1 <= id_len <= ID_MAX or len(unit) != expected:
            return Rejection(MALFORMED, f"length {len(unit)} for kind {kind.name}")
        if unit[_LEAD.size : _LEAD.size + id_len] != self._robot:
            return Rejection(WRONG_ROBOT)
        body, received = unit[:-TAG_SIZE], unit[-TAG_SIZE:]
        if not auth.check(self._key, DOMAIN, body, received):
            return Rejection(BAD_TAG)
        session, seq, t_us, validity = _FIXED.unpack_from(unit, _LEAD.size + id_len)
        offset = _LEAD.size + id_len + _FIXED.size
        t = t_us / 1e6
        message: Message
        if kind is Kind.STATUS:
            state, v, w, acked, rejected, holder = _STATUS.unpack_from(unit, offset)
            if state not in RobotState.__members__.values():
                return Rejection(MALFORMED, f"state {state}")
            message = RobotStatus(RobotState(state), v, w, acked, rejected, seq, t, session, holder)
        else:
            v, w = _VELOCITY.unpack_from(unit, offset) if kind is Kind.VELOCITY else (0.0, 0.0)
            message = Command(kind, v, w, seq, t, validity, session)
        if not (math.isfinite(message.v) and math.isfinite(message.w)):
            return Rejection(MALFORMED, "velocity not finite")
        return Authentic(message, session, seq, t, validity)
