"""`nerfoot check-capture DIR`: validate a calibration capture (exit 2 on a malformed one)
and report whether training will work on it (exit 1 when it would fail), with a contact
sheet of its frames, boxes and verdicts (docs/capture-record.md)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)

SHEET = "check.png"


def register(tree: CommandTree) -> None:
    """Add `nerfoot check-capture`."""
    parser = tree.command(
        "check-capture",
        _check,
        help="validate a nerfoot-capture/1 folder (exit 2 with the file and field at fault) "
        "and say whether training will work on it (exit 1 with the reasons when not)",
    )
    parser.add_argument("capture", type=Path, help="capture folder")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    parser.add_argument(
        "--sheet", type=Path, help=f"contact sheet PNG to write (default CAPTURE/{SHEET})"
    )


def _check(args: argparse.Namespace) -> int:
    from nerfoot.formats.capture import load_capture  # noqa: PLC0415 (import-light CLI)
    from trainer.capture.readiness import assess  # noqa: PLC0415
    from trainer.capture.sheet import write_sheet  # noqa: PLC0415

    cap = load_capture(args.capture)
    readiness = assess(cap)
    sheet = write_sheet(cap, readiness, args.sheet or cap.root / SHEET)
    summary = {
        "capture": str(cap.root),
        "name": cap.name,
        "frames": cap.frame_count,
        "boxes": len(cap.boxes),
        "width": cap.camera.width,
        "height": cap.camera.height,
        "fps": cap.fps,
        "camera_height_m": cap.camera_height_m,
        "robot_length_m": cap.robot_length_m,
        "facing_camera_frame": cap.facing_camera_frame,
        "verdicts": readiness.to_json(),
        "ok": readiness.ok,
        "sheet": str(sheet),
    }
    if args.json:
        emit_json(summary)
    else:
        print(
            f"{cap.root}: valid nerfoot-capture/1, {cap.frame_count} frames of "
            f"{cap.camera.width}x{cap.camera.height}, {len(cap.boxes)} boxes"
        )
        for name, v in readiness.verdicts.items():
            limit = "" if v.threshold is None else f" (threshold {v.threshold:g})"
            print(f"  {'ok  ' if v.ok else 'FAIL'} {name}: {v.value}{limit}: {v.reason}")
        print(f"training would {'work' if readiness.ok else 'fail'}; sheet: {sheet}")
    for name, v in readiness.verdicts.items():
        if not v.ok:
            print(f"nerfoot: check-capture: {name}: {v.reason}", file=sys.stderr)
    return 0 if readiness.ok else 1
