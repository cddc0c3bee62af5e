"""`nerfoot record SOURCE --out DIR`: record the robot's calibration spin from a camera into
a `nerfoot-capture/1` folder (docs/capture-record.md)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError


def register(tree: CommandTree) -> None:
    """Add `nerfoot record`."""
    parser = tree.command(
        "record",
        _record,
        help="record the robot's spin from a camera (file, rtsp://, http://, /dev/videoN) "
        "into a capture folder; Ctrl-C stops early and keeps what was recorded",
    )
    parser.add_argument("source", help="video file, rtsp:// or http:// URL, /dev/videoN")
    parser.add_argument("--out", type=Path, required=True, help="capture folder to write")
    parser.add_argument(
        "--seconds", type=float, required=True, help="how long to record (the stream's clock)"
    )
    scale = parser.add_mutually_exclusive_group(required=True)
    scale.add_argument("--camera-height", type=float, help="camera centre above the floor, m")
    scale.add_argument("--robot-length", type=float, help="the robot's length along x, m")
    lens = parser.add_mutually_exclusive_group(required=True)
    lens.add_argument(
        "--camera", type=Path, help="camera.json of the lens (nerfoot lens calibrate)"
    )
    lens.add_argument(
        "--hfov", type=float, help="horizontal field of view, degrees (a pinhole guess)"
    )
    parser.add_argument("--fps-cap", type=float, help="keep at most this many frames a second")
    parser.add_argument(
        "--preview", type=int, metavar="PORT", help="serve an MJPEG preview on 127.0.0.1:PORT"
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


@contextmanager
def _stop_on_signals() -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM (the recording then ends cleanly, keeping what it
    has); the previous handlers are back afterwards."""
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _settings(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError  # noqa: PLC0415

    from trainer.capture.record import RecordSettings  # noqa: PLC0415 (import-light CLI)

    try:
        return RecordSettings(
            source=args.source,
            out=args.out,
            seconds=args.seconds,
            camera_height_m=args.camera_height,
            robot_length_m=args.robot_length,
            camera_file=args.camera,
            hfov_deg=args.hfov,
            fps_cap=args.fps_cap,
        )
    except ValidationError as exc:
        raise InputError.from_validation(exc) from None


def _record(args: argparse.Namespace) -> int:
    from trainer.capture.preview import Preview  # noqa: PLC0415
    from trainer.capture.progress import RecordProgress  # noqa: PLC0415
    from trainer.capture.record import RecordError, record  # noqa: PLC0415

    settings = _settings(args)
    with ExitStack() as stack:
        stop = stack.enter_context(_stop_on_signals())
        on_frame: Callable[[Any], None] | None = None
        if args.preview is not None:
            on_frame = stack.enter_context(Preview(args.preview)).show
        bar = stack.enter_context(RecordProgress(settings.seconds))
        try:
            result = record(settings, stop, on_frame=on_frame, progress=bar.update)
        except RecordError as exc:
            print(f"nerfoot: record: {exc}", file=sys.stderr)
            return 1
    summary = result.summary()
    if args.json:
        emit_json(summary)
    else:
        print(
            f"{result.out}: {result.frames} frames, {result.fps:.2f} fps ({result.clock} clock), "
            f"{result.duplicates} duplicates, {summary['drops']} drops "
            f"({summary['missing_frames']} frames missing); stopped: {result.stopped}\n"
            f"{summary['boxes']} boxed ({summary['boxes_flagged']} frames flagged)\n"
            f"next: nerfoot check-capture {result.out}"
        )
    if not result.complete:
        print(f"nerfoot: record: {result.stopped}; kept {result.frames} frames", file=sys.stderr)
        return 1
    return 0
