"""`nerfoot demo --out DIR`: what exists so far, end to end, in one command.

For now: a simulated calibration capture, a simulated evaluation set, and a contact sheet
picture of both with their ground truth drawn in.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)


def register(tree: CommandTree) -> None:
    """Add `nerfoot demo`."""
    parser = tree.command(
        "demo",
        _demo,
        help="run the pipeline's parts that exist on simulated data and say what was made",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for everything made")
    parser.add_argument("--robot", default="husky", help="'husky' or a path to a URDF")
    parser.add_argument("--seed", type=int, default=1, help="random seed")
    parser.add_argument("--frames", type=int, default=150, help="capture frames")
    parser.add_argument("--count", type=int, default=200, help="evaluation images")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _demo(args: argparse.Namespace) -> int:
    from nerfoot.sim.capture import generate_capture  # noqa: PLC0415 (pybullet on demand)
    from nerfoot.sim.evalset import generate_evalset  # noqa: PLC0415
    from nerfoot.sim.sheet import contact_sheet  # noqa: PLC0415

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    capture = generate_capture(
        out / "capture", robot=args.robot, frames=args.frames, seed=args.seed
    )
    evalset = generate_evalset(
        out / "evalset", robot=args.robot, count=args.count, seed=args.seed + 1000
    )
    sheet = contact_sheet(out / "capture", out / "evalset", out / "contact_sheet.png")
    made = {
        "capture": {"path": str(out / "capture"), **capture},
        "evalset": {"path": str(out / "evalset"), **evalset},
        "contact_sheet": str(sheet),
    }
    if args.json:
        emit_json(made)
        return 0
    print(f"made in {out}/:")
    print(
        f"  capture/    simulated calibration capture: {capture['frames']} frames, "
        f"{capture['boxes']} boxes, truth/ ({capture['seconds']:.1f} s)"
    )
    print(
        f"  evalset/    simulated evaluation set: {evalset['count']} images with footprint "
        f"masks ({evalset['seconds']:.1f} s)"
    )
    print("  contact_sheet.png  capture frames (box, silhouette, footprint) and evaluation images")
    return 0
