"""`nerfoot boxes CAPTURE`: find the robot's box in every frame of a spin capture."""

from __future__ import annotations

import argparse
import logging

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)

BOXES_JSON = "boxes.json"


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
    from nerfoot.atomic import write_json  # noqa: PLC0415
    from nerfoot.formats.capture import Box, load_capture, write_boxes  # noqa: PLC0415
    from trainer.capture.boxes import find_boxes  # noqa: PLC0415

    capture = load_capture(args.capture, boxes=False)
    first = Box(*args.box) if args.box is not None else None
    result = find_boxes(capture, method=args.method, first_box=first)
    summary = {"capture": str(capture.root), **result.summary()}
    write_json(capture.root / BOXES_JSON, summary)
    if not result.boxes:
        log.error("no frame got a box; %s left as it was", capture.boxes_file)
        status = 1
    else:
        write_boxes(capture.root / capture.boxes_file, result.boxes)
        status = 0
    if args.json:
        emit_json(summary)
    else:
        print(
            f"{capture.root}: {summary['frames_boxed']} of {summary['frames']} frames boxed "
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
