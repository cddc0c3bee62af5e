"""The drivers' error hierarchy: callers catch what they can handle.

DriverError
├── ConfigError      bad transport name or options (raised at open time)
├── CommandError     a command that cannot be sent (NaN velocity, bad validity window)
├── KeyFileError     a key file that is missing, malformed or readable by others
├── TransportError   bytes could not be moved (port gone, session closed, bus down)
├── ProtocolError    a frame that does not parse (decoders report these as rejections)
└── AuthError        a frame that parses but fails authentication or freshness
"""

from __future__ import annotations


class DriverError(Exception):
    """Base of every error raised by the drivers package."""


class ConfigError(DriverError, ValueError):
    """A transport name or option that is unknown or invalid."""


class CommandError(DriverError, ValueError):
    """A command that cannot be sent as asked (not finite, validity window out of range)."""


class KeyFileError(DriverError):
    """A key file that cannot be used: missing, wrong size, bad hex, or readable by others."""


class TransportError(DriverError):
    """The transport could not move bytes: open, write or read failed, or it is closed."""


class ProtocolError(DriverError):
    """A frame that is malformed: wrong length, version, type or framing."""


class AuthError(DriverError):
    """A well-formed frame that failed authentication, replay or freshness checks."""
