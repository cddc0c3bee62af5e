"""A virtual null-modem cable: two pseudo-terminals joined by a relay thread (as socat does).

Two processes open the two ends (`a`, `b`: stable symlinks to /dev/pts/N) as serial ports.
`unplug` and `plug` make the ports disappear and come back, as a USB adapter does. Used by
the tests, `nerfoot bench transport` and robot simulators; it is Linux/POSIX only.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import tty
from pathlib import Path

from drivers.closing import Closing

log = logging.getLogger(__name__)


class NullModem(Closing):
    """Relays bytes between two pty pairs; ends appear as `folder`/a and `folder`/b."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.a, self.b = folder / "a", folder / "b"
        self._fds: list[int] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.plug()

    def plug(self) -> None:
        """Create the ports (again) and start relaying."""
        masters = []
        for link in (self.a, self.b):
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line editing, before anyone opens the port
            link.unlink(missing_ok=True)
            link.symlink_to(os.ttyname(slave))
            masters.append(master)
            self._fds += [master, slave]
        self._stop.clear()
        self._thread = threading.Thread(target=self._relay, args=masters, daemon=True)
        self._thread.start()

    def unplug(self) -> None:
        """Stop relaying and close both pty pairs: the ports are gone."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        for fd in self._fds:
            os.close(fd)
        self._fds = []
        for link in (self.a, self.b):
            link.unlink(missing_ok=True)

    close = unplug

    def _relay(self, x: int, y: int) -> None:
        peer = {x: y, y: x}
        while not self._stop.is_set():
            ready, _, _ = select.select([x, y], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                    os.write(peer[fd], data)
                except OSError as exc:
                    log.debug("null modem: %s", exc)
