"""Serial framing: a wire frame plus its CRC-32C, COBS-encoded and ended by a zero byte.

COBS leaves no zero byte inside a frame, so a receiver that joins mid-stream or reads
garbage resynchronises at the next zero. The CRC catches line noise before the (costlier)
tag check; the tag, not the CRC, is what makes a frame trusted.
"""

from __future__ import annotations

from collections.abc import Sequence

import crc32c
from cobs import cobs

from drivers.codec import BAD_CRC, MALFORMED, Authentic, Codec, Message, Rejection
from drivers.freshness import Freshness
from drivers.wire import MAX_FRAME, WireCodec

DELIMITER = b"\x00"
CRC_SIZE = 4
# the longest COBS encoding of a valid frame (one overhead byte per 254, plus the first)
MAX_ENCODED = MAX_FRAME + CRC_SIZE + (MAX_FRAME + CRC_SIZE) // 254 + 1


class SerialCodec(Codec[bytes]):
    """Wire frames in COBS/CRC-32C framing; a unit is what lies between two zero bytes."""

    def __init__(self, inner: WireCodec) -> None:
        self._inner = inner

    def encode(self, message: Message) -> Sequence[bytes]:
        """One COBS-encoded frame with its trailing delimiter."""
        return [frame(unit) for unit in self._inner.encode(message)]

    def decode(self, unit: bytes, fresh: Freshness) -> Authentic | Rejection | None:
        """Check length, COBS and CRC, then authenticate the wire frame inside."""
        if not unit:
            return None  # back-to-back delimiters: nothing between them
        if len(unit) > MAX_ENCODED:
            return Rejection(MALFORMED, f"serial frame of {len(unit)} bytes")
        try:
            raw = cobs.decode(unit)
        except cobs.DecodeError:
            return Rejection(MALFORMED, "bad COBS")
        if len(raw) <= CRC_SIZE:
            return Rejection(MALFORMED, "serial frame too short")
        body, crc = raw[:-CRC_SIZE], raw[-CRC_SIZE:]
        if crc32c.crc32c(body).to_bytes(CRC_SIZE, "little") != crc:
            return Rejection(BAD_CRC)
        return self._inner.decode(body, fresh)


def frame(payload: bytes) -> bytes:
    """`payload` with its CRC-32C (little-endian), COBS-encoded, plus the delimiter."""
    crc = crc32c.crc32c(payload).to_bytes(CRC_SIZE, "little")
    return bytes(cobs.encode(payload + crc)) + DELIMITER


class Deframer:
    """Splits a byte stream at zero bytes; a run longer than MAX_ENCODED is cut short.

    An over-long run yields one unit of MAX_ENCODED + 1 bytes (which decodes as malformed)
    and the rest is dropped until the next delimiter, so memory stays bounded on garbage.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False

    def feed(self, data: bytes) -> list[bytes]:
        """The complete units in `data` (and what was buffered before)."""
        units: list[bytes] = []
        *parts, rest = data.split(DELIMITER)
        for part in parts:
            if not self._overflow:
                self._buf += part
                units.append(bytes(self._buf[: MAX_ENCODED + 1]))
            self._buf.clear()
            self._overflow = False
        if not self._overflow:
            self._buf += rest
            if len(self._buf) > MAX_ENCODED:
                units.append(bytes(self._buf[: MAX_ENCODED + 1]))
                self._buf.clear()
                self._overflow = True
        return units
