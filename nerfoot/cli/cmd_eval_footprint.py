"""`nerfoot eval footprint DIR TRUTH --json`: footprint and camera pose against the truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_figures


def register(tree: CommandTree) -> None:
    """Add `nerfoot eval footprint`."""
    parser = tree.command(
        "footprint",
        _eval,
        group="eval",
        help="a work folder's (or bundle's) footprint and camera pose against a simulated truth",
        description=(
            "Compare footprint.json (or a bundle's robot.footprint_m) with truth/footprint.json "
            "in the robot frame (IoU, Hausdorff, area error; the area must never be under the "
            "truth's), and the camera's height and tilt over the floor with the truth's."
        ),
    )
    parser.add_argument("dir", type=Path, help="work folder of `nerfoot train`, or a bundle")
    parser.add_argument("truth", type=Path, help="simulated capture folder or its truth/ folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _eval(args: argparse.Namespace) -> int:
    from trainer.footprint.evaluate import evaluate_footprint  # noqa: PLC0415 (import-light CLI)

    result = evaluate_footprint(args.dir, args.truth)
    emit_figures(result, args.json)
    return 0
