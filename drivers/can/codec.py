"""CAN frames for drive-by-wire, laid out by the shipped DBC file and built with cantools.

Classic CAN (8 data bytes), after AUTOSAR SecOC: a message is an optional SYNC frame (high
32 bits of the 64-bit counter and the session), one data frame (command or status, with
counter bits 16..31), and an AUTH frame (counter bits 0..15 and a 48-bit truncated
HMAC-SHA256). The tag covers the full counter, so the receiver's reconstruction of the bits
not sent is itself authenticated. CAN FD: one 48-byte frame with every field and a 128-bit tag.
docs/protocol.md gives the layouts and what 48 bits are worth.
"""

from __future__ import annotations

import functools
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import cantools

from drivers import auth
from drivers.codec import (
    BAD_TAG,
    MALFORMED,
    UNSYNCED,
    Authentic,
    Codec,
    Message,
    Rejection,
)
from drivers.freshness import Freshness
from drivers.messages import COMMAND_KINDS, Command, Kind, RobotState, RobotStatus
from drivers.wire import STATUS_VALIDITY_MS

DOMAIN = b"nerfoot/can/1"
CLASSIC_TAG = 6
FD_TAG = 16
SYNC_PERIOD_S = 0.5
_SYNCED_KINDS = frozenset({Kind.HEARTBEAT, Kind.CLAIM})
VELOCITY_MAX = 32.767  # what a signed 16-bit signal in mm/s can hold
_MAC_INPUT = struct.Struct("<HQI")
LOW32 = 0xFFFFFFFF


@dataclass(frozen=True)
class CanFrame:
    """One CAN frame as the transport moves it (11-bit identifier)."""

    arbitration_id: int
    data: bytes
    fd: bool = False


@dataclass(frozen=True)
class Direction:
    """The DBC messages one end sends: data, AUTH, SYNC and the FD form."""

    data: Any
    auth: Any
    sync: Any
    fd: Any
    fd_mac_offset: int

    @property
    def frame_ids(self) -> frozenset[int]:
        """The identifiers of every frame of this direction."""
        return frozenset(m.frame_id for m in (self.data, self.auth, self.sync, self.fd))


@functools.cache
def database() -> Any:
    """The shipped DBC (drivers/can/nerfoot.dbc), loaded once."""
    text = resources.files("drivers.can").joinpath("nerfoot.dbc").read_text(encoding="utf-8")
    return cantools.database.load_string(text, database_format="dbc")


@functools.cache
def direction(prefix: str) -> Direction:
    """The messages of `prefix` (NERFOOT_CMD from gateways, NERFOOT_STATUS from robots)."""
    db = database()
    fd = db.get_message_by_name(f"{prefix}_FD")
    mac_offset = fd.get_signal_by_name("MacLo").start // 8
    return Direction(
        db.get_message_by_name(prefix),
        db.get_message_by_name(f"{prefix}_AUTH"),
        db.get_message_by_name(f"{prefix}_SYNC"),
        fd,
        mac_offset,
    )


def _velocity(x: float) -> float:
    return max(-VELOCITY_MAX, min(VELOCITY_MAX, x))


class CanCodec(Codec[CanFrame]):
    """Encodes what one end sends (`outgoing`) and authenticates what it receives (`incoming`).

    `fd` picks the encoding it sends; it decodes both. The pending SYNC and data frames of a
    classic message are framing state only: nothing acts on them before the AUTH frame.
    """

    def __init__(self, key: bytes, robot_id: str, outgoing: str, incoming: str, fd: bool) -> None:
        self._key = key
        self._robot = robot_id.encode("utf-8") + b"\x00"
        self._out = direction(outgoing)
        self._in = direction(incoming)
        self._kind_in = Command if incoming == "NERFOOT_CMD" else RobotStatus
        self.fd = fd
        self._last_sync: float | None = None
        self._pending_sync: bytes | None = None
        self._pending_data: bytes | None = None
        self.incoming_ids = self._in.frame_ids

    def _mac_input(self, data_id: int, seq: int, session: int, payload: bytes) -> bytes:
        return self._robot + _MAC_INPUT.pack(data_id, seq, session) + payload

    # -- encoding

    def encode(self, message: Message) -> Sequence[CanFrame]:
        """FD: one frame. Classic: [SYNC], data, AUTH; a SYNC every SYNC_PERIOD_S, before
        every heartbeat and claim, and after a claim (often a session's first frame)."""
        fields = self._fields(message)
        if self.fd:
            return [self._encode_fd(message, fields)]
        now = time.monotonic()
        frames = []
        sync = b""
        if (
            self._last_sync is None
            or now - self._last_sync >= SYNC_PERIOD_S
            or (isinstance(message, Command) and message.kind in _SYNCED_KINDS)
        ):
            sync = self._out.sync.encode({"SeqHigh": message.seq >> 32, "Session": message.session})
            frames.append(CanFrame(self._out.sync.frame_id, sync))
            self._last_sync = now
        if isinstance(message, Command) and message.kind is Kind.CLAIM:
            # the next frame carries a SYNC too: a claim that starts a session is committed on
            # the receiver's worker while its transport thread may already rebuild the next
            # frame's counter, which without a SYNC would find none yet (`unsynced`)
            self._last_sync = None
        fields["SeqMid"] = (message.seq >> 16) & 0xFFFF
        data = self._out.data.encode(fields)
        mac_input = self._mac_input(
            self._out.data.frame_id, message.seq, message.session, data + sync
        )
        mac = auth.tag(self._key, DOMAIN, mac_input, CLASSIC_TAG)
        auth_data = self._out.auth.encode(
            {"SeqLow": message.seq & 0xFFFF, "Mac": int.from_bytes(mac, "little")}
        )
        frames += [
            CanFrame(self._out.data.frame_id, data),
            CanFrame(self._out.auth.frame_id, auth_data),
        ]
        return frames

    def _fields(self, message: Message) -> dict[str, Any]:
        if isinstance(message, Command):
            return {
                "Kind": int(message.kind),
                "ValidityMs": message.validity_ms,
                "V": _velocity(message.v),
                "W": _velocity(message.w),
            }
        return {
            "State": int(message.state),
            "Rejected": min(message.rejected, 4095 if not self.fd else 65535),
            "V": _velocity(message.v),
            "W": _velocity(message.w),
        }

    def _encode_fd(self, message: Message, fields: dict[str, Any]) -> CanFrame:
        fields |= {"Session": message.session, "Seq": message.seq, "MacLo": 0, "MacHi": 0}
        if isinstance(message, Command):
            fields["TimeMs"] = round(message.t * 1000) & LOW32
        else:
            fields["AckSeq"] = message.last_seq
        msg = self._out.fd
        data = msg.encode(fields)
        head = data[: self._out.fd_mac_offset]
        mac_input = self._mac_input(msg.frame_id, message.seq, message.session, head)
        mac = auth.tag(self._key, DOMAIN, mac_input, FD_TAG)
        fields["MacLo"] = int.from_bytes(mac[:8], "little")
        fields["MacHi"] = int.from_bytes(mac[8:], "little")
        return CanFrame(msg.frame_id, msg.encode(fields), fd=True)

    # -- decoding

    def decode(self, unit: CanFrame, fresh: Freshness) -> Authentic | Rejection | None:
        """Authenticate a frame; classic data and SYNC frames wait for their AUTH frame."""
        ident, data = unit.arbitration_id, bytes(unit.data)
        if ident == self._in.fd.frame_id:
            return self._decode_fd(data)
        if ident not in self.incoming_ids:
            return None
        if len(data) != 8:
            self._pending_sync = self._pending_data = None
            return Rejection(MALFORMED, f"frame {ident:#x} has {len(data)} bytes")
        if ident == self._in.sync.frame_id:
            self._pending_sync, self._pending_data = data, None
            return None
        if ident == self._in.data.frame_id:
            dropped = self._pending_data is not None
            self._pending_data = data
            return Rejection(MALFORMED, "data frame without AUTH") if dropped else None
        sync, body = self._pending_sync, self._pending_data
        self._pending_sync = self._pending_data = None
        if body is None:
            return Rejection(MALFORMED, "AUTH frame without data frame")
        return self._authenticate_classic(sync, body, data, fresh)

    def _authenticate_classic(
        self, sync: bytes | None, body: bytes, auth_data: bytes, fresh: Freshness
    ) -> Authentic | Rejection:
        auth_fields = self._in.auth.decode(auth_data, decode_choices=False)
        fields = self._in.data.decode(body, decode_choices=False, scaling=True)
        low = (int(fields["SeqMid"]) << 16) | int(auth_fields["SeqLow"])
        if sync is not None:
            sync_fields = self._in.sync.decode(sync, decode_choices=False)
            seq = (int(sync_fields["SeqHigh"]) << 32) | low
            session = int(sync_fields["Session"])
        elif fresh.last_seq is None or fresh.session is None:
            return Rejection(UNSYNCED)
        else:
            # the smallest counter above the last accepted one with these low 32 bits
            seq = (fresh.last_seq & ~LOW32) | low
            if seq <= fresh.last_seq:
                seq += 1 << 32
            session = fresh.session
        if seq >= 1 << 64:
            return Rejection(MALFORMED, "counter overflow")
        mac = int(auth_fields["Mac"]).to_bytes(CLASSIC_TAG, "little")
        mac_input = self._mac_input(self._in.data.frame_id, seq, session, body + (sync or b""))
        if not auth.check(self._key, DOMAIN, mac_input, mac):
            return Rejection(BAD_TAG)
        return self._message(fields, seq, session, None)

    def _decode_fd(self, data: bytes) -> Authentic | Rejection:
        msg = self._in.fd
        if len(data) != msg.length:
            return Rejection(MALFORMED, f"FD frame has {len(data)} bytes")
        fields = msg.decode(data, decode_choices=False, scaling=True)
        seq, session = int(fields["Seq"]), int(fields["Session"])
        off = self._in.fd_mac_offset
        mac = data[off : off + FD_TAG]
        if any(data[off + FD_TAG :]):
            return Rejection(MALFORMED, "FD padding not zero")
        mac_input = self._mac_input(msg.frame_id, seq, session, data[:off])
        if not auth.check(self._key, DOMAIN, mac_input, mac):
            return Rejection(BAD_TAG)
        return self._message(fields, seq, session, fields.get("AckSeq"))

    def _message(
        self, fields: dict[str, Any], seq: int, session: int, ack: Any
    ) -> Authentic | Rejection:
        # the tag verified: the sender's counter (microseconds) is its clock on CAN
        t = seq / 1e6
        v, w = float(fields["V"]), float(fields["W"])
        if self._kind_in is Command:
            kind = int(fields["Kind"])
            if kind not in {int(k) for k in COMMAND_KINDS}:
                return Rejection(MALFORMED, f"kind {kind}")
            validity = int(fields["ValidityMs"])
            message: Message = Command(Kind(kind), v, w, seq, t, validity, session)
            return Authentic(message, session, seq, t, validity)
        state = int(fields["State"])
        if state not in {int(s) for s in RobotState}:
            return Rejection(MALFORMED, f"state {state}")
        status = RobotStatus(
            RobotState(state), v, w, int(ack or 0), int(fields["Rejected"]), seq, t, session
        )
        return Authentic(status, session, seq, t, STATUS_VALIDITY_MS)
