"""The track log: JSON lines of the robots' floor poses as each camera saw them, written by
the gateway (`track_log` in its config) and read by `nerfoot site register`.

One object a line: `{"t", "camera", "robot", "x", "y", "yaw", "confidence"}`. `t` is the
frame's capture time in Unix seconds (the gateway's wall clock, so the logs of several
gateways with synchronised clocks merge), `x`, `y` metres and `yaw` radians in the
camera's floor frame as the running bundle calibrated it, `confidence` the pose fit's.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from nerfoot.errors import InputError
from nerfoot.formats.textfile import read_text

log = logging.getLogger(__name__)


class TrackRecord(BaseModel):
    """One robot as one camera's frame showed it (the pose fit the tracker accepted)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    t: float = Field(description="the frame's capture time, Unix seconds")
    camera: str = Field(min_length=1, description="the gateway config's camera name")
    robot: str = Field(min_length=1, description="robot id")
    x: float = Field(description="floor frame x, metres")
    y: float = Field(description="floor frame y, metres")
    yaw: float = Field(description="heading, radians counter-clockwise from floor x")
    confidence: float = Field(ge=0, le=1, description="the pose fit's confidence")

    def line(self) -> str:
        """The record as one line of the log (newline included)."""
        return json.dumps(self.model_dump(), separators=(",", ":")) + "\n"


def read_track_log(path: Path) -> list[TrackRecord]:
    """Every record of a track log; InputError naming the file and the line at fault. A
    last line without its newline (the gateway stopped while writing it) is skipped."""
    lines = read_text(path).split("\n")
    if lines[-1]:
        log.warning("%s: its last line is incomplete, skipped", path)
    records = []
    for number, line in enumerate(lines[:-1], start=1):
        if not line.strip():
            continue
        try:
            records.append(TrackRecord.model_validate_json(line))
        except ValidationError as exc:
            raise InputError.from_validation(exc, path=path, prefix=f"line {number}") from None
    return records


def read_track_logs(paths: Iterable[Path]) -> list[TrackRecord]:
    """The records of several logs (several gateways, or several runs), in time order."""
    records = [r for path in paths for r in read_track_log(path)]
    return sorted(records, key=lambda r: r.t)
