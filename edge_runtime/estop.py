"""Per-robot e-stop latches that survive a daemon restart (ISO 13850: only a reset releases).

The latches live in `<state_dir>/estop.json` as `{"latched": ["r1", ...]}`, written whole,
atomically and fsynced (`drivers.state.write_state`). Robots of the file that are not in the
config keep their entry, so a robot taken out of the config and put back is still
e-stopped. A file that exists but cannot be read latches every robot: an e-stop is never
guessed away.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from pathlib import Path

from drivers.errors import ConfigError
from drivers.state import default_state_dir, read_state, write_state

log = logging.getLogger(__name__)

FILE_NAME = "estop.json"


def estop_path(state_dir: Path | None) -> Path:
    """The latch file in `state_dir` (the drivers' default state folder when None)."""
    return (state_dir or default_state_dir()) / FILE_NAME


class EstopLatches:
    """Which robots are e-stopped. A latch takes effect at once and is persisted by `save`;
    a clear is persisted first and takes effect only once it is on disk. Each latch bumps
    the robot's `epoch`, so a clear decided before a newer latch never undoes it."""

    def __init__(self, path: Path, robots: Iterable[str]) -> None:
        self.path = path
        self._lock = threading.Lock()
        try:
            stored = read_state(path).get("latched", [])
            if not isinstance(stored, list) or not all(isinstance(r, str) for r in stored):
                raise ConfigError(f"{path}: latched: must be a list of robot ids")
            self._latched = set(stored)
        except ConfigError as exc:
            log.error("%s; every robot is kept e-stopped until an operator clears it", exc)
            self._latched = set(robots)
        self._epoch: dict[str, int] = {}
        for rid in sorted(self._latched):
            log.warning("robot %s: e-stop latched (from %s)", rid, path)

    def latched(self, rid: str) -> bool:
        """Whether robot `rid` is e-stopped."""
        with self._lock:
            return rid in self._latched

    def epoch(self, rid: str) -> int:
        """How many times robot `rid` was latched since start (pass it to `clear`)."""
        with self._lock:
            return self._epoch.get(rid, 0)

    def latch(self, rid: str) -> None:
        """E-stop robot `rid` now (in memory; `save` persists it)."""
        with self._lock:
            self._latched.add(rid)
            self._epoch[rid] = self._epoch.get(rid, 0) + 1

    def save(self) -> None:
        """Write the current latches to disk (blocking: run it off the event loop)."""
        with self._lock:
            write_state(self.path, {"latched": sorted(self._latched)})

    def clear(self, rid: str, epoch: int) -> bool:
        """Release robot `rid` unless it was latched again after `epoch` was read (False).
        Written to disk first, then released in memory, so a crash or a failed write
        (OSError, raised) leaves the robot e-stopped. Blocking: run it off the event loop."""
        with self._lock:
            if self._epoch.get(rid, 0) != epoch:
                return False
            write_state(self.path, {"latched": sorted(self._latched - {rid})})
            self._latched.discard(rid)
            return True
