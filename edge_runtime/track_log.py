"""The daemon's track log (`track_log` in the config): every pose fit a tracker accepted,
one JSON line each (`nerfoot.formats.tracks`), for `nerfoot site register`.

Lines are written in order on a thread of their own, so a slow disk never holds up the
loop; a write that fails (disk full, folder gone) is logged once and the log stops, and
the daemon goes on driving: the log is for registration, never for control.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TextIO

from pydantic import ValidationError

from edge_runtime.perception.pose import Observation
from nerfoot.formats.tracks import TrackRecord

log = logging.getLogger(__name__)


class TrackLog:
    """Appends accepted observations to a track log file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="track-log")
        self._file: TextIO | None = None
        self._failed = False

    def record(self, robot: str, observation: Observation) -> None:
        """Queue one accepted observation of `robot` (its capture time on the wall clock)."""
        wall_t = observation.t + (time.time() - time.monotonic())
        pose = observation.pose
        fields: dict[str, float | str] = {
            "t": wall_t,
            "camera": observation.camera,
            "robot": robot,
            "x": pose.x,
            "y": pose.y,
            "yaw": pose.yaw,
            "confidence": observation.confidence,
        }
        self._pool.submit(self._write, fields)

    def _write(self, fields: dict[str, float | str]) -> None:
        if self._failed:
            return
        try:
            line = TrackRecord.model_validate(fields).line()
        except ValidationError:  # a value the log's readers refuse is no record
            return
        try:
            if self._file is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = self.path.open("a", encoding="utf-8")
            self._file.write(line)
            self._file.flush()
        except OSError as exc:
            self._failed = True
            log.error("track log %s: %s; no more records are written", self.path, exc)

    def close(self) -> None:
        """Write what is queued and close the file."""
        self._pool.shutdown(wait=True)
        if self._file is not None:
            self._file.close()
            self._file = None
