"""How messages become transport units and back; one codec per encoding (wire bytes, CAN frames)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

from drivers.messages import Command, RobotStatus

if TYPE_CHECKING:
    from drivers.freshness import Freshness  # which imports the reasons below

U = TypeVar("U")
Message = Command | RobotStatus

# rejection reasons, as printed by `nerfoot robot listen --json` and counted in stats
MALFORMED = "malformed"
BAD_TAG = "bad_tag"
BAD_CRC = "bad_crc"
WRONG_ROBOT = "wrong_robot"
REPLAY = "replay"
STALE = "stale"
UNSYNCED = "unsynced"
INTERNAL = "internal"  # the receiver failed on a message (a bug); it stopped the robot
NOT_HOLDER = "not_holder"  # a velocity command from a session that does not hold the lease
LEASE_HELD = "lease_held"  # a claim while another session's lease is live


@dataclass(frozen=True)
class Rejection:
    """A unit that was refused, and why (one of the reason constants above)."""

    reason: str
    detail: str = ""


@dataclass(frozen=True)
class Authentic:
    """A message whose tag verified; its freshness is still to be checked.

    `validity_ms` is the window the message grants (status replies carry the link's default).
    """

    message: Message
    session: int
    seq: int
    t: float
    validity_ms: int


class Codec(ABC, Generic[U]):
    """Encodes messages to units and authenticates units back into messages.

    `decode` never raises on bad input: it returns a Rejection, or None when the unit is
    only part of a message (the first CAN frames of a message). It only reads `fresh`, the
    receiver's freshness state (encodings that send only the low bits of the counter need the
    last accepted value), and never changes it.
    """

    @abstractmethod
    def encode(self, message: Message) -> Sequence[U]:
        """The units that carry `message`, signed."""

    @abstractmethod
    def decode(self, unit: U, fresh: Freshness) -> Authentic | Rejection | None:
        """Parse and authenticate one unit."""
