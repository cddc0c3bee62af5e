"""A recording's frame times: which clock they come from, `timestamps.csv`, the measured
frame rate and the gaps where the stream lost frames."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from edge_runtime.sources.reader import stream_reading
from nerfoot.atomic import write_text

TIMESTAMPS = "timestamps.csv"
TIMESTAMPS_HEADER = ("frame", "t_s")
DROP_GAP_RATIO = 1.5
"""A gap between two recorded frames longer than this many median intervals is a drop: the
stream's intervals jitter by a fraction of one (network, encoder), a lost frame doubles one."""

Clock = Literal["stream", "arrival"]


@dataclass(frozen=True)
class Reading:
    """When one picture came: the stream's own timestamp (ms; None where it has none) and
    the monotonic arrival time (s)."""

    stream_ms: float | None
    arrival_s: float


@dataclass(frozen=True)
class Gaps:
    """The drops of a recording: gaps over `DROP_GAP_RATIO` median intervals."""

    drops: int
    """gaps longer than DROP_GAP_RATIO median intervals"""
    missing_frames: int
    """frames those gaps should have held, at the median interval"""
    median_interval_s: float
    longest_gap_s: float


def frame_times(readings: Sequence[Reading]) -> tuple[Clock, list[float]]:
    """Seconds since the first reading, on the stream's clock where it has one, else on
    the arrival clock.

    The stream clock is used when its readings increase from some frame on to the end;
    frames before that one (OpenCV gives an RTSP stream's first frame or two no timestamp)
    are put back from it at the median interval of the rest.
    """
    stream = [stream_reading(r.stream_ms) for r in readings]
    first = next((i for i in range(len(stream)) if stream[i] is not None), None)
    tail = [s for s in stream[first:] if s is not None] if first is not None else []
    if first is None or len(tail) < len(stream) - first or len(tail) < 2:
        return "arrival", [r.arrival_s - readings[0].arrival_s for r in readings]
    ms = np.asarray(tail, dtype=np.float64)
    steps = np.diff(ms)
    if np.any(steps <= 0.0):
        return "arrival", [r.arrival_s - readings[0].arrival_s for r in readings]
    step = float(np.median(steps))
    lead = [ms[0] - step * (first - i) for i in range(first)]
    times = np.concatenate([lead, ms]) / 1000.0
    return "stream", (times - times[0]).tolist()


def measured_fps(times: Sequence[float]) -> float | None:
    """Frames per second over the recording (None with fewer than two frames)."""
    if len(times) < 2 or times[-1] <= times[0]:
        return None
    return (len(times) - 1) / (times[-1] - times[0])


def gaps(times: Sequence[float]) -> Gaps:
    """The drops in `times` (seconds, increasing)."""
    if len(times) < 3:
        return Gaps(0, 0, 0.0, 0.0)
    steps = np.diff(np.asarray(times, dtype=np.float64))
    median = float(np.median(steps))
    long = steps[steps > DROP_GAP_RATIO * median]
    missing = int(np.sum(np.round(long / median) - 1)) if median > 0 else 0
    return Gaps(len(long), max(missing, len(long)), median, float(steps.max()))


def write_timestamps(path: Path, times: Sequence[float]) -> None:
    """`timestamps.csv`: `frame,t_s` per recorded frame, microsecond resolution."""
    lines = [",".join(TIMESTAMPS_HEADER)]
    lines += [f"{i},{t:.6f}" for i, t in enumerate(times)]
    write_text(path, "\n".join(lines) + "\n")
