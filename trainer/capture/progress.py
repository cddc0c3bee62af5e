"""A recording's progress on stderr: a rich progress bar on a terminal (rich comes with the
`train` extra), else a log line every `LOG_EVERY_S` (the gateway's install, or a log file)."""

from __future__ import annotations

import logging
import sys
import time
from types import TracebackType
from typing import Any

log = logging.getLogger(__name__)

LOG_EVERY_S = 5.0
"""Seconds between progress lines without a terminal: a 60-s spin gives a dozen lines."""


class RecordProgress:
    """`update(seconds, frames)` as the recording runs, inside `with`."""

    def __init__(self, total_s: float) -> None:
        self.total_s = total_s
        self._bar: Any = None
        self._task: Any = None
        self._logged = time.monotonic()

    def __enter__(self) -> RecordProgress:
        if sys.stderr.isatty():
            try:
                from rich.console import Console  # noqa: PLC0415 (the train extra)
                from rich.progress import Progress  # noqa: PLC0415
            except ImportError:
                return self
            self._bar = Progress(console=Console(stderr=True), transient=False)
            self._bar.start()
            self._task = self._bar.add_task("recording", total=self.total_s)
        return self

    def update(self, seconds: float, frames: int) -> None:
        """The recording has run `seconds` and kept `frames`."""
        if self._bar is not None:
            self._bar.update(
                self._task, completed=min(seconds, self.total_s), description=f"{frames} frames"
            )
            return
        now = time.monotonic()
        if now - self._logged >= LOG_EVERY_S:
            self._logged = now
            log.info("recording: %.1f of %g s, %d frames", seconds, self.total_s, frames)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._bar is not None:
            self._bar.stop()
