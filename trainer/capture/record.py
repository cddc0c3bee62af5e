"""`nerfoot record`: the robot's spin from a real camera, straight into a `nerfoot-capture/1`
folder (SPEC), written atomically: the frames go to a temporary folder beside the target,
which is renamed into place only once capture.json and its files are complete, the robot's
boxes found in the recorded frames (`trainer.capture.boxes`, as `nerfoot boxes` does).

The stream is read through the gateway's own camera source (`edge_runtime.sources`, the
`opencv` backend: files, RTSP/HTTP URLs, /dev/videoN, with its open and read timeouts), so
a camera that `nerfoot edge run` can read can be recorded. Frames are stored as numbered
JPEGs at quality 95 (`FRAMES_PATTERN`) rather than an H.264 video: each frame is on disk
the moment it is read, so a recording stopped any way (Ctrl-C, SIGTERM, the camera going
away) keeps every frame so far with no container left to finalise; it needs no encoder
beyond OpenCV's, so the gateway's install records too (PyAV's libx264 is only in the
`bench` and `dev` extras); and JPEG at 95 encodes a 1080p frame in about 6 ms.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
from pydantic import BaseModel, ConfigDict, Field, model_validator

from edge_runtime.sources.base import CameraSource, Image, SourceError
from edge_runtime.sources.reader import RepeatCheck, stream_reading
from nerfoot.atomic import atomic_path, write_json
from nerfoot.errors import InputError
from nerfoot.formats.camera_file import load_camera_json
from nerfoot.formats.capture import write_boxes, write_capture_json
from nerfoot.geometry import Camera
from nerfoot.sim.outputs import check_replaceable
from trainer.capture.boxes import box_capture
from trainer.capture.stream import open_stream
from trainer.capture.timing import (
    TIMESTAMPS,
    Reading,
    frame_times,
    gaps,
    measured_fps,
    write_timestamps,
)

log = logging.getLogger(__name__)

FRAMES_PATTERN = "frames/%06d.jpg"
JPEG_QUALITY = 95
"""High enough that the trainer's masks and features see the sensor, not the codec."""
RECORD_JSON = "record.json"


class RecordError(Exception):
    """A recording that left no capture (too few frames); the CLI's exit status 1."""


class RecordSettings(BaseModel):
    """What `nerfoot record` records, from where, and what it writes into capture.json."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    source: str = Field(description="video file, rtsp:// or http:// URL, /dev/videoN")
    out: Path = Field(description="the capture folder to write")
    seconds: float = Field(gt=0, description="how long to record, on the stream's clock")
    camera_height_m: float | None = Field(
        default=None, gt=0, description="camera centre above the floor (the capture's scale)"
    )
    robot_length_m: float | None = Field(
        default=None, gt=0, description="the robot's extent along its x axis (the scale)"
    )
    camera_file: Path | None = Field(
        default=None, description="camera.json from `nerfoot lens calibrate`"
    )
    hfov_deg: float | None = Field(
        default=None, gt=0, lt=180, description="horizontal field of view, for a pinhole guess"
    )
    fps_cap: float | None = Field(
        default=None, gt=0, le=120, description="keep at most this many frames a second"
    )
    open_timeout_s: float = Field(default=10.0, gt=0, description="the stream's open timeout")
    read_timeout_s: float = Field(default=5.0, gt=0, description="the stream's read timeout")

    @model_validator(mode="after")
    def _one_of_each(self) -> RecordSettings:
        if (self.camera_height_m is None) == (self.robot_length_m is None):
            raise ValueError("give exactly one of --camera-height or --robot-length")
        if (self.camera_file is None) == (self.hfov_deg is None):
            raise ValueError("give exactly one of --camera or --hfov")
        return self


@dataclass
class RecordResult:
    """What a recording wrote and saw; `summary()` is the command's report."""

    out: Path
    frames: int
    fps: float
    clock: str
    duplicates: int
    skipped: int
    """frames left out by the fps cap"""
    stopped: str
    """why it stopped: "seconds", "signal", "end of stream" or "source error: ..." """
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Whether the recording ran as asked (its time, a signal or the file's end)."""
        return not self.stopped.startswith("source error")

    def summary(self) -> dict[str, Any]:
        """The report printed by `nerfoot record` and kept in record.json."""
        return {
            "out": str(self.out),
            "frames": self.frames,
            "fps": self.fps,
            "clock": self.clock,
            "duplicates": self.duplicates,
            "skipped_by_fps_cap": self.skipped,
            "stopped": self.stopped,
            **self.report,
        }


@dataclass
class _Take:
    """The frames kept so far and every new picture's reading (for the drops)."""

    readings: list[Reading] = field(default_factory=list)
    kept: list[int] = field(default_factory=list)
    """indices into readings of the frames written"""
    duplicates: int = 0
    skipped: int = 0


def _open(settings: RecordSettings) -> CameraSource:
    return open_stream(
        settings.source,
        open_timeout_s=settings.open_timeout_s,
        read_timeout_s=settings.read_timeout_s,
    )


def _camera(settings: RecordSettings, image: Image) -> Camera:
    """The capture's camera: the camera file's (its size checked against the stream's), or
    a pinhole from the field of view."""
    h, w = image.shape[:2]
    if settings.camera_file is not None:
        camera = load_camera_json(settings.camera_file)
        if (camera.width, camera.height) != (w, h):
            raise InputError(
                f"is {camera.width}x{camera.height} but the stream is {w}x{h}",
                path=settings.camera_file,
                field="camera.width",
            )
        return camera
    assert settings.hfov_deg is not None
    log.warning(
        "camera: a pinhole guessed from --hfov %g (no lens distortion, focal length from the "
        "nominal field of view) costs footprint accuracy; calibrate the lens and pass --camera",
        settings.hfov_deg,
    )
    return Camera.from_hfov(w, h, settings.hfov_deg)


class _Clock:
    """The recording's running time for `--seconds` and the fps cap: the stream's own
    clock once it gives readings, else the arrival time."""

    def __init__(self) -> None:
        self._stream0: float | None = None
        self._arrival0: float | None = None

    def elapsed(self, reading: Reading) -> float:
        """Seconds since the first picture."""
        if self._arrival0 is None:
            self._arrival0 = reading.arrival_s
        ms = stream_reading(reading.stream_ms)
        if ms is None:
            return reading.arrival_s - self._arrival0
        if self._stream0 is None:
            self._stream0 = ms - 1000.0 * (reading.arrival_s - self._arrival0)
        return (ms - self._stream0) / 1000.0


def _read_loop(
    source: CameraSource,
    settings: RecordSettings,
    write: Callable[[Image], None],
    stop: threading.Event,
    progress: Callable[[float, int], None],
) -> tuple[_Take, str]:
    """Read until the time is up, `stop` is set, or the stream ends or fails; `write` each
    frame kept. Repeats are counted, not kept (as the gateway's reader refuses them)."""
    take = _Take()
    repeats = RepeatCheck()
    clock = _Clock()
    period = 1.0 / settings.fps_cap if settings.fps_cap else 0.0
    next_t = 0.0
    while not stop.is_set():
        try:
            image = source.read()
        except SourceError as exc:
            return take, f"source error: {exc}"
        if image is None:
            return take, "end of stream"
        reading = Reading(source.stream_ms(), time.monotonic())
        if repeats.repeated(image, reading.stream_ms):
            take.duplicates += 1
            continue
        t = clock.elapsed(reading)
        if t >= settings.seconds:
            return take, "seconds"
        take.readings.append(reading)
        if t + 1e-9 < next_t:
            take.skipped += 1
            continue
        next_t = max(next_t + period, t - period)
        write(image)
        take.kept.append(len(take.readings) - 1)
        progress(t, len(take.kept))
    return take, "signal"


class _JpegFrames:
    """Writes each frame as `FRAMES_PATTERN` in the folder; the first fixes the camera."""

    def __init__(self, folder: Path, settings: RecordSettings) -> None:
        self.folder = folder
        self.settings = settings
        self.camera: Camera | None = None
        self.count = 0
        (folder / "frames").mkdir(parents=True)

    def __call__(self, image: Image) -> None:
        if self.camera is None:
            self.camera = _camera(self.settings, image)
        path = self.folder / (FRAMES_PATTERN % self.count)
        if not cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
            raise OSError(f"cannot write {path}")
        self.count += 1


def record(
    settings: RecordSettings,
    stop: threading.Event,
    on_frame: Callable[[Image], None] | None = None,
    progress: Callable[[float, int], None] | None = None,
) -> RecordResult:
    """Record `settings.source` into `settings.out`; `stop` ends it early, keeping what was
    recorded. `on_frame` sees each kept frame (the preview), `progress(seconds, frames)`."""
    check_replaceable(settings.out, "capture.json")
    source = _open(settings)
    log.info("recording %s for %g s into %s", settings.source, settings.seconds, settings.out)
    try:
        with atomic_path(settings.out) as tmp:
            sink = _JpegFrames(tmp, settings)

            def write(image: Image) -> None:
                sink(image)
                if on_frame is not None:
                    on_frame(image)

            take, stopped = _read_loop(
                source, settings, write, stop, progress or (lambda _t, _n: None)
            )
            result = _finish(tmp, settings, sink, take, stopped)
    finally:
        source.close()
    log.info(
        "recorded %d frames at %.2f fps into %s (%s), %d boxed; next: nerfoot check-capture %s",
        result.frames,
        result.fps,
        settings.out,
        result.stopped,
        result.report["boxes"],
        settings.out,
    )
    return result


def _finish(
    folder: Path, settings: RecordSettings, sink: _JpegFrames, take: _Take, stopped: str
) -> RecordResult:
    """capture.json, timestamps.csv, boxes.csv and record.json for the frames written."""
    if sink.camera is None or len(take.kept) < 2:
        raise RecordError(f"recorded {len(take.kept)} frames, a capture needs 2 ({stopped})")
    clock, every = frame_times(take.readings)
    times = [every[i] for i in take.kept]
    t0 = times[0]
    times = [t - t0 for t in times]
    fps = measured_fps(times)
    if fps is None:
        raise RecordError(f"the frames' times do not advance ({clock} clock)")
    lost = gaps(every)
    write_timestamps(folder / TIMESTAMPS, times)
    write_boxes(folder / "boxes.csv", {})  # the capture is whole before its boxes are found
    write_capture_json(
        folder,
        sink.camera,
        fps,
        frames=FRAMES_PATTERN,
        camera_height_m=settings.camera_height_m,
        robot_length_m=settings.robot_length_m,
    )
    boxes = box_capture(folder)
    result = RecordResult(
        out=settings.out,
        frames=len(take.kept),
        fps=round(fps, 6),
        clock=clock,
        duplicates=take.duplicates,
        skipped=take.skipped,
        stopped=stopped,
        report={
            "source": settings.source,
            "seconds": round(times[-1], 6),
            "drops": lost.drops,
            "missing_frames": lost.missing_frames,
            "median_interval_s": round(lost.median_interval_s, 6),
            "longest_gap_s": round(lost.longest_gap_s, 6),
            "camera": str(settings.camera_file) if settings.camera_file else "hfov",
            "boxes": len(boxes.boxes),
            "boxes_flagged": len(boxes.flagged),
            "next": f"nerfoot check-capture {settings.out}",
        },
    )
    write_json(folder / RECORD_JSON, result.summary())
    return result
