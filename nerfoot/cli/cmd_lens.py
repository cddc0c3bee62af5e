"""`nerfoot lens calibrate` and `nerfoot lens compare`: a camera's intrinsics for capture.json."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from nerfoot.cli.tree import CommandTree, board_corners, emit_figures, emit_json, resolution
from nerfoot.errors import InputError

log = logging.getLogger(__name__)

EXIT_REFUSED = 1
_FLAGS = {
    "cols": "--board",
    "rows": "--board",
    "square_mm": "--square-mm",
    "sample_hz": "--sample-hz",
    "max_frames": "--max-frames",
}
"""The option behind each `LensSettings` field."""


def _calibrate(args: argparse.Namespace) -> int:
    from pydantic import ValidationError  # noqa: PLC0415 (import-light CLI)

    from nerfoot.formats.camera_file import write_camera_json  # noqa: PLC0415
    from trainer.capture.lens import (  # noqa: PLC0415
        LensCalibration,
        LensSettings,
        RecordingRefusedError,
        calibrate_lens,
        fov_camera,
    )

    result: LensCalibration
    if args.hfov is not None:
        if args.source is not None:
            raise InputError("give a SOURCE or --hfov, not both", field="--hfov")
        if args.size is None:
            raise InputError("--hfov needs the image size", field="--size")
        result = fov_camera(args.size[0], args.size[1], args.hfov)
    else:
        if args.source is None:
            raise InputError(
                "give a SOURCE to calibrate from, or --hfov and --size", field="SOURCE"
            )
        if args.board is None or args.square_mm is None:
            field = "--board" if args.board is None else "--square-mm"
            raise InputError("needed to calibrate from a SOURCE", field=field)
        try:
            settings = LensSettings(
                cols=args.board[0],
                rows=args.board[1],
                square_mm=args.square_mm,
                sample_hz=args.sample_hz,
                max_frames=args.max_frames,
            )
        except ValidationError as exc:
            key = str(exc.errors()[0]["loc"][0])
            raise InputError(exc.errors()[0]["msg"], field=_FLAGS.get(key, key)) from None
        try:
            result = calibrate_lens(args.source, settings)
        except RecordingRefusedError as exc:
            print(f"nerfoot: refused: {exc}", file=sys.stderr)
            if args.json:
                emit_json({"ok": False, "reason": str(exc), "calibration": exc.figures})
            return EXIT_REFUSED
    written = write_camera_json(args.out, result.camera, result.report)
    if args.json:
        emit_json({"ok": True, "out": str(args.out), **written})
    else:
        cam = result.camera
        rms = result.report.get("rms_px")
        how = f"RMS {rms:.3f} px" if rms is not None else f"from hfov {args.hfov:g} deg"
        intrinsics = f"fx {cam.fx:.1f} fy {cam.fy:.1f} cx {cam.cx:.1f} cy {cam.cy:.1f}"
        print(f"wrote {args.out}: {intrinsics} ({how})")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from nerfoot.formats.camera_file import load_camera_json  # noqa: PLC0415 (import-light CLI)
    from trainer.capture.compare import camera_gap  # noqa: PLC0415

    emit_figures(camera_gap(load_camera_json(args.camera), load_camera_json(args.truth)), args.json)
    return 0


def register(tree: CommandTree) -> None:
    """Add `lens calibrate` and `lens compare`."""
    cal = tree.command(
        "calibrate",
        _calibrate,
        help="a camera's K and distortion from a chessboard recording, as camera.json",
        description="Calibrate a camera from a recording of a printed chessboard waved in "
        "front of it (a video file, an RTSP/HTTP URL, /dev/videoN or a folder of images), or "
        "write the uncalibrated pinhole of --hfov and --size. Exit 1 when the recording "
        "cannot fix the lens (the reason says what to film again), 2 for bad input.",
        group="lens",
    )
    cal.add_argument(
        "source", nargs="?", metavar="SOURCE", help="video file, URL, /dev/videoN or image folder"
    )
    cal.add_argument("--board", type=board_corners, help="inner corners COLSxROWS, e.g. 9x6")
    cal.add_argument("--square-mm", type=float, help="side of a printed square, mm (measure it)")
    cal.add_argument("--out", type=Path, required=True, help="camera.json to write")
    cal.add_argument("--hfov", type=float, help="no calibration: horizontal field of view, degrees")
    cal.add_argument("--size", type=resolution, help="image size WIDTHxHEIGHT (with --hfov)")
    cal.add_argument(
        "--sample-hz", type=float, default=3.0, help="frames examined per second of video"
    )
    cal.add_argument("--max-frames", type=int, help="stop after this many frames (live streams)")
    cal.add_argument("--json", action="store_true", help="print the result as one JSON object")
    cmp = tree.command(
        "compare",
        _compare,
        help="pixel gap between two camera.json models of one camera (e.g. against a truth)",
        group="lens",
    )
    cmp.add_argument("camera", type=Path, metavar="CAMERA", help="camera.json to judge")
    cmp.add_argument(
        "truth", type=Path, metavar="TRUTH", help="camera.json taken as right (truth/camera.json)"
    )
    cmp.add_argument("--json", action="store_true", help="print one JSON object")
