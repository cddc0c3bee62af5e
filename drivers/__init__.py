"""Drive-by-wire: the authenticated command protocol, its transports and the robot receiver.

Depends on nothing else in the project and never imports torch. The gateway opens a
`CommandLink` with `open_link`; a robot runs a `Receiver`. The protocol is in docs/protocol.md.
"""

from drivers.errors import (
    AuthError,
    CommandError,
    ConfigError,
    DriverError,
    KeyFileError,
    ProtocolError,
    TransportError,
)
from drivers.keys import generate_key, load_key, write_key
from drivers.link import CommandLink, LinkStats, open_link
from drivers.messages import Command, Kind, Limits, RobotState, RobotStatus
from drivers.receiver import ActuatorOutput, Receiver, ReceiverStats, Rejected, Setpoint
from drivers.transport import TRANSPORTS, Role, Transport

__all__ = [
    "TRANSPORTS",
    "ActuatorOutput",
    "AuthError",
    "Command",
    "CommandError",
    "CommandLink",
    "ConfigError",
    "DriverError",
    "KeyFileError",
    "Kind",
    "Limits",
    "LinkStats",
    "ProtocolError",
    "Receiver",
    "ReceiverStats",
    "Rejected",
    "RobotState",
    "RobotStatus",
    "Role",
    "Setpoint",
    "Transport",
    "TransportError",
    "generate_key",
    "load_key",
    "open_link",
    "write_key",
]
