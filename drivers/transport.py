"""The one small interface every transport backend implements, and the name registry.

Backends only move units (bytes, or CAN frames) and report their connection state; signing,
clamping, freshness and logging live once in `CommandLink` and `Receiver`. A backend is
picked by name and imported lazily, as python-can's interface map does.
"""

from __future__ import annotations

import enum
import importlib
import re
from abc import abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Generic, TypeVar

import pydantic

from drivers.closing import Closing
from drivers.codec import Codec
from drivers.errors import ConfigError
from drivers.messages import COMMAND_KINDS, Kind

U = TypeVar("U")
M = TypeVar("M", bound=pydantic.BaseModel)

TRANSPORTS: dict[str, str] = {
    "zenoh": "drivers.zenoh.transport:ZenohTransport",
    "serial": "drivers.serial.transport:SerialTransport",
    "can": "drivers.can.transport:CanTransport",
}

ROBOT_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")


class Role(enum.Enum):
    """Which end of the link a transport serves: the gateway sends commands, the robot status."""

    GATEWAY = "gateway"
    ROBOT = "robot"

    @property
    def accepts(self) -> frozenset[Kind]:
        """The message kinds this end may receive."""
        return COMMAND_KINDS if self is Role.ROBOT else frozenset({Kind.STATUS})


class Transport(Closing, Generic[U]):
    """Moves units between a gateway and one robot.

    `open` starts delivering every received unit to `on_unit`, from a backend thread that the
    callback must never block. `write` sends units in order or raises TransportError.
    `close` is idempotent.
    """

    def __init__(self, robot_id: str, role: Role, options: Mapping[str, Any]) -> None:
        self.robot_id = robot_id
        self.role = role

    @abstractmethod
    def codec(self, key: bytes) -> Codec[U]:
        """The encoding this transport carries, for this end of the link."""

    @abstractmethod
    def open(self, on_unit: Callable[[U], None]) -> None:
        """Connect and start delivering received units."""

    @abstractmethod
    def write(self, units: Sequence[U]) -> None:
        """Send units, in order."""

    @property
    @abstractmethod
    def connected(self) -> bool:
        """Whether the transport believes it can reach the other end now."""


def transport_class(name: str) -> type[Transport[Any]]:
    """The backend registered under `name`, imported on first use."""
    try:
        target = TRANSPORTS[name]
    except KeyError:
        known = ", ".join(sorted(TRANSPORTS))
        raise ConfigError(f"transport: unknown transport {name!r} (known: {known})") from None
    module_name, _, class_name = target.partition(":")
    cls: type[Transport[Any]] = getattr(importlib.import_module(module_name), class_name)
    return cls


def check_robot_id(robot_id: str) -> str:
    """`robot_id` if it is 1 to 32 letters, digits, '-' or '_' (it becomes a zenoh key)."""
    if not ROBOT_ID.fullmatch(robot_id):
        raise ConfigError(f"robot_id: {robot_id!r} must be 1 to 32 letters, digits, '-' or '_'")
    return robot_id


def parse_options(model: type[M], transport: str, options: Mapping[str, Any]) -> M:
    """Transport options validated by a pydantic model; errors name the option."""
    try:
        return model.model_validate(dict(options))
    except pydantic.ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "options"
        raise ConfigError(f"{transport} options: {field}: {first['msg']}") from None
