"""systemd's service notification protocol (sd_notify(3)): readiness, watchdog, status.

Written by hand on purpose: the protocol is one datagram of newline-separated `KEY=value`
lines to the AF_UNIX socket named in `$NOTIFY_SOCKET` (a path, or `@name` in the abstract
namespace), which systemd documents as a stable interface. `systemd-python` would need the
libsystemd headers and a compiler on every gateway, and `sdnotify`, the small pure-Python
package, has had no release since 2017. Without `$NOTIFY_SOCKET` (not under systemd, or
`Type=exec`) every call is a no-op.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger(__name__)


class Notifier:
    """Sends notifications to the service manager named by the environment."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self.address: str | None = None
        if address.startswith("@"):
            self.address = "\0" + address[1:]
        elif address.startswith("/"):
            self.address = address
        self.watchdog_s = _watchdog_period(env)
        """`WatchdogSec=` as systemd passed it in `$WATCHDOG_USEC` (None: no watchdog)"""
        self._socket: socket.socket | None = None
        self._failed = False

    @property
    def enabled(self) -> bool:
        """Whether a service manager listens."""
        return self.address is not None

    def send(self, **fields: str | int) -> bool:
        """One notification, e.g. `send(READY=1, STATUS="...")`; False when it was not sent
        (no manager, or the socket refused it: logged once, never raised, since a daemon
        that drives robots must not end because its supervisor went away)."""
        if self.address is None:
            return False
        message = "\n".join(f"{k}={_one_line(str(v))}" for k, v in fields.items()).encode()
        try:
            if self._socket is None:
                kind = socket.SOCK_DGRAM | socket.SOCK_CLOEXEC
                self._socket = socket.socket(socket.AF_UNIX, kind)
            self._socket.sendto(message, self.address)
        except OSError as exc:
            if not self._failed:
                log.warning("systemd notification not sent to %r: %s", self.address, exc)
            self._failed = True
            return False
        return True

    def close(self) -> None:
        """Release the socket."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None


def _watchdog_period(env: Mapping[str, str]) -> float | None:
    """`$WATCHDOG_USEC` in seconds, when it is meant for this process (`$WATCHDOG_PID`
    absent or ours) and a positive integer; None otherwise."""
    pid = env.get("WATCHDOG_PID")
    if pid is not None and pid != str(os.getpid()):
        return None
    try:
        usec = int(env.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    return usec / 1e6 if usec > 0 else None


def _one_line(value: str) -> str:
    """A newline would start another assignment: fold it."""
    return " ".join(value.splitlines())
