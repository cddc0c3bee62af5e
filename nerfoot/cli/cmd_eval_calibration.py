"""`nerfoot eval calibration BUNDLE --camera NAME TRUTH --json`: a calibrated camera
against a simulated capture's truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_figures


def register(tree: CommandTree) -> None:
    """Add `nerfoot eval calibration`."""
    parser = tree.command(
        "calibration",
        _eval_calibration,
        help="a bundle's calibrated camera against a simulated capture's truth/",
        group="eval",
    )
    parser.add_argument("bundle", type=Path, help="bundle folder")
    parser.add_argument("--camera", required=True, help="the bundle's camera to evaluate")
    parser.add_argument("truth", type=Path, help="the calibration capture's truth/ folder")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _eval_calibration(args: argparse.Namespace) -> int:
    from trainer.calibrate.evaluate import evaluate_calibration  # noqa: PLC0415 (import-light)

    emit_figures(evaluate_calibration(args.bundle, args.camera, args.truth), args.json)
    return 0
