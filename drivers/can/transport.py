"""CAN transport (python-can, any interface): frames laid out by drivers/can/nerfoot.dbc.

Sends CAN FD when the bus supports it (or `fd` says so), classic frames otherwise; receives
both. A reader thread hands frames of the incoming direction to the link end.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import can
import pydantic

from drivers.can.codec import CanCodec, CanFrame, direction
from drivers.codec import Codec
from drivers.errors import TransportError
from drivers.transport import Role, Transport, parse_options

log = logging.getLogger(__name__)

PREFIX = {Role.GATEWAY: "NERFOOT_CMD", Role.ROBOT: "NERFOOT_STATUS"}
FD_PROTOCOLS = {can.CanProtocol.CAN_FD, can.CanProtocol.CAN_FD_NON_ISO}


class CanOptions(pydantic.BaseModel):
    """Options of the CAN transport."""

    model_config = pydantic.ConfigDict(extra="forbid")

    interface: str = pydantic.Field("virtual", description="python-can interface name")
    channel: str = pydantic.Field("nerfoot", description="CAN channel, e.g. can0")
    bitrate: int | None = pydantic.Field(None, description="bit rate, where the interface sets it")
    fd: bool | None = pydantic.Field(
        None, description="send CAN FD frames; default: when the bus reports FD support"
    )


class CanTransport(Transport[CanFrame]):
    """Drive-by-wire frames on a python-can bus."""

    def __init__(self, robot_id: str, role: Role, options: Mapping[str, Any]) -> None:
        super().__init__(robot_id, role, options)
        self._opts = parse_options(CanOptions, "can", options)
        self._outgoing = PREFIX[role]
        self._incoming = PREFIX[Role.ROBOT if role is Role.GATEWAY else Role.GATEWAY]
        self._bus: can.BusABC | None = None
        self._fd = False
        self._ok = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _open_bus(self) -> can.BusABC:
        kwargs: dict[str, Any] = {"interface": self._opts.interface, "channel": self._opts.channel}
        if self._opts.bitrate is not None:
            kwargs["bitrate"] = self._opts.bitrate
        if self._opts.fd:
            kwargs["fd"] = True
            if self._opts.interface == "virtual":
                kwargs["protocol"] = can.CanProtocol.CAN_FD
        try:
            bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportError(
                f"can: cannot open {self._opts.interface}:{self._opts.channel}: {exc}"
            ) from None
        bus.set_filters(
            [
                {"can_id": i, "can_mask": 0x7FF, "extended": False}
                for i in direction(self._incoming).frame_ids
            ]
        )
        self._fd = self._opts.fd if self._opts.fd is not None else bus.protocol in FD_PROTOCOLS
        return bus

    def codec(self, key: bytes) -> Codec[CanFrame]:
        """The DBC codec; sends FD frames if this bus does FD. Opens the bus if needed."""
        if self._bus is None:
            self._bus = self._open_bus()
        return CanCodec(key, self.robot_id, self._outgoing, self._incoming, self._fd)

    def open(self, on_unit: Callable[[CanFrame], None]) -> None:
        """Start the reader thread."""
        if self._bus is None:
            self._bus = self._open_bus()
        self._ok = True
        self._thread = threading.Thread(
            target=self._read, args=(self._bus, on_unit), name=f"can-{self.robot_id}", daemon=True
        )
        self._thread.start()
        log.info(
            "can %s for %s on %s:%s (%s)",
            self.role.value,
            self.robot_id,
            self._opts.interface,
            self._opts.channel,
            "FD" if self._fd else "classic",
        )

    def _read(self, bus: can.BusABC, on_unit: Callable[[CanFrame], None]) -> None:
        while not self._stop.is_set():
            try:
                msg = bus.recv(timeout=0.05)
            except (can.CanError, OSError) as exc:
                self._ok = False
                log.warning("can: receive failed: %s", exc)
                self._stop.wait(0.1)
                continue
            if msg is not None and not msg.is_error_frame and not msg.is_remote_frame:
                on_unit(CanFrame(msg.arbitration_id, bytes(msg.data), bool(msg.is_fd)))

    def write(self, units: Sequence[CanFrame]) -> None:
        """Send the frames in order."""
        bus = self._bus
        if bus is None or self._stop.is_set():
            raise TransportError("can: transport is closed")
        try:
            for unit in units:
                bus.send(
                    can.Message(
                        arbitration_id=unit.arbitration_id,
                        data=unit.data,
                        is_extended_id=False,
                        is_fd=unit.fd,
                        bitrate_switch=unit.fd,
                    ),
                    timeout=0.05,
                )
        except (can.CanError, OSError) as exc:
            self._ok = False
            raise TransportError(f"can: send failed: {exc}") from None
        self._ok = True

    @property
    def connected(self) -> bool:
        """The bus is open and its last operation succeeded."""
        return self._bus is not None and self._ok and not self._stop.is_set()

    def close(self) -> None:
        """Stop the reader and shut the bus down; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        bus, self._bus = self._bus, None
        if bus is not None:
            bus.shutdown()
