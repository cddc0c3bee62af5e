"""`nerfoot boxes CAPTURE`: find the robot's box in every frame of a spin capture."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)


def _box(text: str) -> tuple[float, float, float, float]:
    try:
        x1, y1, x2, y2 = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("expected four numbers: X1,Y1,X2,Y2") from None
    if not (x1 < x2 and y1 < y2):
        raise argparse.ArgumentTypeError("expected X1 < X2 and Y1 < Y2")
    return x1, y1, x2, y2


def _boxes(args: argparse.Namespace) -> int:
    # imported here: the command tree stays import-light (no pydantic models of the trainer)
    from nerfoot.formats.capture import Box  # noqa: PLC0415
    from trainer.capture.boxes import box_capture  # noqa: PLC0415

    first = Box(*args.box) if args.box is not None else None
    result = box_capture(Path(args.capture), method=args.method, first_box=first)
    summary = {"capture": str(args.capture), **result.summary()}
    status = 0 if result.boxes else 1
    if args.json:
        emit_json(summary)
    else:
        print(
            f"{args.capture}: {summary['frames_boxed']} of {summary['frames']} frames boxed "
            f"({result.method}), {summary['frames_flagged']} flagged {summary['reasons']}"
        )
    return status


def register(tree: CommandTree) -> None:
    """Add `nerfoot boxes`."""
    parser = tree.command(
        "boxes",
        _boxes,
        help="find the robot's box per frame of a spin capture; rewrites boxes.csv, "
        "writes boxes.json (flagged frames and why)",
    )
    parser.add_argument("capture", help="nerfoot-capture/1 folder (boxes.csv may be missing)")
    parser.add_argument(
        "--method",
        choices=["mog2", "knn"],
        default="mog2",
        help="OpenCV background subtractor that finds what moves",
    )
    parser.add_argument(
        "--box",
        type=_box,
        default=None,
        help="the robot's box X1,Y1,X2,Y2 on frame 0: an OpenCV MIL tracker follows it",
    )
    parser.add_argument("--json", action="store_true", help="print boxes.json on stdout")
