"""`nerfoot check-capture DIR`: validate a calibration capture before training on it."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot check-capture`."""
    parser = tree.command(
        "check-capture",
        _check,
        help="validate a nerfoot-capture/1 folder (exit 2 with the file and field at fault)",
    )
    parser.add_argument("capture", type=Path, help="capture folder")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _check(args: argparse.Namespace) -> int:
    from nerfoot.formats.capture import load_capture  # noqa: PLC0415 (import-light CLI)

    cap = load_capture(args.capture)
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
    }
    if args.json:
        emit_json(summary)
    else:
        print(
            f"{cap.root}: valid nerfoot-capture/1, {cap.frame_count} frames of "
            f"{cap.camera.width}x{cap.camera.height}, {len(cap.boxes)} boxes"
        )
    return 0
