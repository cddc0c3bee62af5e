"""Serial transport (pyserial: a device path or any URL pyserial opens).

Frames are COBS with CRC-32C (drivers/serial/framing.py). A reader thread deframes the byte
stream; when the port fails or disappears it is closed and reopened every `reopen_s` until
it is back, and writes fail fast with TransportError meanwhile.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import pydantic
import serial

from drivers.codec import Codec
from drivers.errors import TransportError
from drivers.serial.framing import Deframer, SerialCodec
from drivers.transport import Role, Transport, parse_options
from drivers.wire import WireCodec

log = logging.getLogger(__name__)


class SerialOptions(pydantic.BaseModel):
    """Options of the serial transport."""

    model_config = pydantic.ConfigDict(extra="forbid")

    port: str = pydantic.Field(description="device or pyserial URL, e.g. /dev/ttyUSB0")
    baudrate: int = pydantic.Field(115200, gt=0, description="line speed, bit/s")
    reopen_s: float = pydantic.Field(0.2, gt=0, description="wait between reopen attempts")


class SerialTransport(Transport[bytes]):
    """Framed wire messages over a serial line."""

    def __init__(self, robot_id: str, role: Role, options: Mapping[str, Any]) -> None:
        super().__init__(robot_id, role, options)
        self._opts = parse_options(SerialOptions, "serial", options)
        self._port: serial.Serial | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.reopens = 0

    def codec(self, key: bytes) -> Codec[bytes]:
        """Wire frames (128-bit tags) in COBS/CRC-32C framing."""
        return SerialCodec(WireCodec(key, self.robot_id, self.role.accepts))

    def open(self, on_unit: Callable[[bytes], None]) -> None:
        """Open the port (it must exist now) and start the reader thread."""
        self._port = self._try_open()
        if self._port is None:
            raise TransportError(f"serial: cannot open {self._opts.port}")
        self._thread = threading.Thread(
            target=self._read, args=(on_unit,), name=f"serial-{self.robot_id}", daemon=True
        )
        self._thread.start()
        log.info("serial %s for %s on %s", self.role.value, self.robot_id, self._opts.port)

    def _try_open(self) -> serial.Serial | None:
        try:
            port = serial.serial_for_url(
                self._opts.port, baudrate=self._opts.baudrate, timeout=0.05, write_timeout=0.1
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            log.debug("serial: %s not open: %s", self._opts.port, exc)
            return None
        return port

    def _drop(self, port: serial.Serial, why: object) -> None:
        with self._lock:
            if self._port is port:
                self._port = None
        log.warning("serial: %s lost (%s); reopening", self._opts.port, why)
        try:
            port.close()
        except (serial.SerialException, OSError):
            log.debug("serial: close after failure failed too")

    def _read(self, on_unit: Callable[[bytes], None]) -> None:
        deframer = Deframer()
        while not self._stop.is_set():
            port = self._port
            if port is None:
                port = self._try_open()
                if port is None:
                    self._stop.wait(self._opts.reopen_s)
                    continue
                with self._lock:
                    self._port = port
                self.reopens += 1
                deframer = Deframer()
                log.info("serial: %s reopened", self._opts.port)
            try:
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial reading a port closed under it by another thread
                if not self._stop.is_set():
                    self._drop(port, exc)
                continue
            for unit in deframer.feed(data):
                on_unit(unit)

    def write(self, units: Sequence[bytes]) -> None:
        """Write the frames; fails fast while the port is away."""
        port = self._port
        if port is None or self._stop.is_set():
            raise TransportError(f"serial: {self._opts.port} is not open")
        try:
            port.write(b"".join(units))
        except (serial.SerialException, OSError) as exc:
            self._drop(port, exc)
            raise TransportError(f"serial: write to {self._opts.port} failed: {exc}") from None

    @property
    def connected(self) -> bool:
        """The port is open."""
        return self._port is not None and not self._stop.is_set()

    def close(self) -> None:
        """Stop the reader and close the port; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        with self._lock:
            port, self._port = self._port, None
        if port is not None:
            port.close()
