"""`nerfoot calibrate CAPTURE --bundle DIR [--name NAME] [--force] [--work DIR] [--json]`."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot calibrate`."""
    parser = tree.command(
        "calibrate",
        _calibrate,
        help="add another camera to a bundle from a short capture of the same robot",
        description=(
            "Run masks and poses on a capture of the bundle's robot spinning in another "
            "camera's view, check that it is the bundle's robot, and write that camera "
            "(K, dist, T_cam_floor, H_img_floor) into the bundle, atomically. A capture of "
            "another robot, one that cannot be posed, or a name already in the bundle "
            "(without --force) is refused and the bundle left as it was."
        ),
    )
    parser.add_argument("capture", type=Path, help="capture folder (nerfoot-capture/1)")
    parser.add_argument("--bundle", type=Path, required=True, help="bundle folder to extend")
    parser.add_argument("--name", help="camera name in the bundle (default: the capture's)")
    parser.add_argument("--force", action="store_true", help="replace a camera of that name")
    parser.add_argument(
        "--work", type=Path, help="keep masks and poses here (default: a temporary folder)"
    )
    parser.add_argument("--profile", default="quick", choices=("quick", "full"))
    parser.add_argument("--json", action="store_true", help="print what was written on stdout")


def _calibrate(args: argparse.Namespace) -> int:
    from trainer.calibrate import CalibrateOptions, calibrate  # noqa: PLC0415 (import-light CLI)

    options = CalibrateOptions(
        name=args.name, force=args.force, work=args.work, profile=args.profile
    )
    result = calibrate(args.capture, args.bundle, options)
    if args.json:
        emit_json(result.to_json())
    return 0
