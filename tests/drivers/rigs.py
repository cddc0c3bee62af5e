"""Test rigs: a real Receiver on each transport and a raw sender that can craft any frame."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from drivers import Command, Kind, Receiver, Rejected, Role, Setpoint
from drivers.can.codec import CanCodec, CanFrame
from drivers.counter import SendCounter
from drivers.serial.framing import frame
from drivers.serial.nullmodem import NullModem
from drivers.transport import Transport, transport_class
from drivers.wire import WireCodec
from tests.drivers.conftest import ROBOT, free_port, wait_for

_channels = itertools.count()


@dataclass
class Rig:
    """A receiver, what it did, and a raw gateway-side transport to attack it with."""

    transport: str
    key: bytes
    receiver: Receiver
    raw: Transport[Any]
    setpoints: list[Setpoint] = field(default_factory=list)
    rejected: list[Rejected] = field(default_factory=list)
    counter: SendCounter = field(default_factory=SendCounter)

    def command(
        self, v: float = 0.1, w: float = 0.0, validity_ms: int = 200, kind: Kind = Kind.VELOCITY
    ) -> Command:
        """A fresh command of this rig's gateway session."""
        return Command(
            kind, v, w, self.counter.next(), time.monotonic(), validity_ms, self.counter.session
        )

    def encode(self, command: Command, robot_id: str = ROBOT) -> list[Any]:
        """Units for `command`: wire frames (zenoh, serial: before framing) or CAN frames."""
        if self.transport == "can":
            return list(self._can_codec(robot_id).encode(command))
        return list(WireCodec(self.key, robot_id, Role.ROBOT.accepts).encode(command))

    _can_codecs: dict[str, CanCodec] = field(default_factory=dict)

    def _can_codec(self, robot_id: str) -> CanCodec:
        if robot_id not in self._can_codecs:
            self._can_codecs[robot_id] = CanCodec(
                self.key, robot_id, "NERFOOT_CMD", "NERFOOT_STATUS", fd=False
            )
        return self._can_codecs[robot_id]

    def send(self, units: Sequence[Any], *, framed: bool = False) -> None:
        """Put units on the transport as they are (serial: each wire frame framed, unless
        `framed` says they already are; a wire frame may itself end in a zero byte)."""
        if self.transport == "serial":
            self.raw.write(list(units) if framed else [frame(u) for u in units])
        else:
            self.raw.write(list(units))

    def outcome(self, before: tuple[int, int]) -> str:
        """Wait for the receiver to act on or reject what was just sent; 'command' or a reason."""
        wait_for(lambda: (len(self.setpoints), len(self.rejected)) != before, 5, "the receiver")
        if len(self.rejected) > before[1]:
            return self.rejected[-1].reason
        return self.setpoints[-1].reason

    def counts(self) -> tuple[int, int]:
        return len(self.setpoints), len(self.rejected)

    def claim(self) -> None:
        """Take the receiver's lease for this rig's session (re-sent until granted: the
        first put on a fresh zenoh session may be lost), so its velocity commands act."""

        def granted() -> bool:
            if self.receiver.holder == self.counter.session:
                return True
            self.send(self.encode(self.command(kind=Kind.CLAIM)))
            time.sleep(0.05)
            return False

        wait_for(granted, 10, "the lease")


def flip_last(unit: Any) -> Any:
    """The unit with its last byte changed (inside the tag)."""
    if isinstance(unit, CanFrame):
        return replace(unit, data=unit.data[:-1] + bytes([unit.data[-1] ^ 0x01]))
    return unit[:-1] + bytes([unit[-1] ^ 0x01])


@contextmanager
def rig(
    transport: str,
    key: bytes,
    tmp_path: Path,
    timeout_s: float = 0.3,
    on_setpoint: Callable[[Setpoint], None] | None = None,
) -> Iterator[Rig]:
    """A Receiver for ROBOT on `transport` and a raw gateway transport connected to it;
    `on_setpoint` also sees each setpoint, on the receiver's thread, once it is recorded."""
    modem = None
    if transport == "zenoh":
        port = free_port()
        rx_opts: dict[str, Any] = {"listen": [f"tcp/127.0.0.1:{port}"]}
        tx_opts: dict[str, Any] = {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}
    elif transport == "serial":
        modem = NullModem(tmp_path / "tty")
        rx_opts, tx_opts = {"port": str(modem.a)}, {"port": str(modem.b)}
    else:
        channel = f"rig{next(_channels)}"
        rx_opts = tx_opts = {"channel": channel, "fd": False}
    setpoints: list[Setpoint] = []
    rejected: list[Rejected] = []

    def output(setpoint: Setpoint) -> None:
        setpoints.append(setpoint)
        if on_setpoint is not None:
            on_setpoint(setpoint)

    receiver = Receiver(
        transport=transport,
        robot_id=ROBOT,
        key=key,
        options=rx_opts,
        timeout_s=timeout_s,
        output=output,
        on_reject=rejected.append,
    )
    raw = transport_class(transport)(ROBOT, Role.GATEWAY, tx_opts)
    try:
        receiver.start()
        raw.open(lambda unit: None)
        if transport == "zenoh":
            wait_for(lambda: raw.connected, 10, "zenoh to connect")
        r = Rig(transport, key, receiver, raw, setpoints, rejected)
        r.claim()
        yield r
    finally:
        raw.close()
        receiver.close()
        if modem is not None:
            modem.unplug()
