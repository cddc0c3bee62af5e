"""What travels over a link, independent of how it is encoded: commands and robot status."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from drivers.errors import CommandError


class Kind(enum.IntEnum):
    """Message type; the numeric value is the type byte on the wire (docs/protocol.md)."""

    VELOCITY = 1
    STOP = 2
    ESTOP = 3
    HEARTBEAT = 4
    STATUS = 5
    RESET = 6
    """releases a latched emergency stop and moves nothing (ISO 13850)"""
    CLAIM = 7
    """asks for the robot's lease: only the holder's velocity commands move it"""
    RELEASE = 8
    """gives the lease back (a handover), so another gateway's claim is granted at once"""


COMMAND_KINDS = frozenset(
    {
        Kind.VELOCITY,
        Kind.STOP,
        Kind.ESTOP,
        Kind.HEARTBEAT,
        Kind.RESET,
        Kind.CLAIM,
        Kind.RELEASE,
    }
)


@dataclass(frozen=True)
class Command:
    """A gateway-to-robot message as actually sent (after clamping) or as accepted.

    `seq` is the link's freshness counter, `t` the gateway's monotonic clock in seconds,
    `validity_ms` how long after `t` the command may be acted on. Stop, estop, reset and
    heartbeat, claim and release carry v = w = 0.
    """

    kind: Kind
    v: float
    w: float
    seq: int
    t: float
    validity_ms: int
    session: int = 0


class RobotState(enum.IntEnum):
    """What the robot is doing, as it reports in its status message."""

    STOPPED = 0
    MOVING = 1
    ESTOPPED = 2


@dataclass(frozen=True)
class RobotStatus:
    """A robot-to-gateway status reply: its state, the setpoint it applies, what it rejected.

    `last_seq` is the last counter it accepted from the lease holder (from anyone, when
    there is none); `holder` the session that holds its lease (0: none; None: this
    encoding does not carry it, CAN).
    """

    state: RobotState
    v: float
    w: float
    last_seq: int
    rejected: int
    seq: int
    t: float
    session: int = 0
    holder: int | None = None


@dataclass(frozen=True)
class Limits:
    """Velocity limits, symmetric about zero, applied by clamping (never by refusing).

    `validity_ms_max` bounds the validity window a gateway may grant a command.
    """

    v_max: float = 1.0
    w_max: float = 1.5
    validity_ms_max: int = 1000

    def __post_init__(self) -> None:
        for name in ("v_max", "w_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise CommandError(f"limits: {name} must be finite and >= 0, got {value}")
        if not 1 <= self.validity_ms_max <= 4095:
            raise CommandError(
                f"limits: validity_ms_max must be in 1..4095, got {self.validity_ms_max}"
            )

    def clamp(self, v: float, w: float) -> tuple[float, float]:
        """(v, w) clamped to the limits; raises CommandError on NaN or infinity."""
        if not (math.isfinite(v) and math.isfinite(w)):
            raise CommandError(f"velocity must be finite, got v={v} w={w}")
        return (max(-self.v_max, min(self.v_max, v)), max(-self.w_max, min(self.w_max, w)))
