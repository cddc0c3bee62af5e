"""`nerfoot sim robot --seed N --out ROBOT.urdf`: a generated robot nobody designed rules for."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json, seed_number


def register(tree: CommandTree) -> None:
    """Add `sim robot`."""
    parser = tree.command(
        "robot",
        _robot,
        group="sim",
        help="a generated robot (boxes and cylinders, 3-6 wheels and casters, overhangs, "
        "masts, bumpers; 0.25-1.2 m long, 0.1-1.5 m tall) as a URDF, textures beside it",
    )
    parser.add_argument(
        "--seed", type=seed_number, required=True, help="which robot: same seed, same bytes"
    )
    parser.add_argument("--out", type=Path, required=True, help="the .urdf file to write")
    parser.add_argument("--json", action="store_true", help="print the robot's summary as JSON")


def _robot(args: argparse.Namespace) -> int:
    from nerfoot.sim.robot_gen import generate_robot  # noqa: PLC0415 (import-light CLI)

    summary = generate_robot(args.seed, args.out)
    if args.json:
        emit_json(summary)
    else:
        print(
            f"wrote {summary['urdf']}: {summary['body']} body, {summary['length_m']:.2f} x "
            f"{summary['width_m']:.2f} x {summary['height_m']:.2f} m, wheels {summary['layout']}"
            f"{' outboard' if summary['wheels_outboard'] else ''}, extras "
            f"{', '.join(summary['extras']) or 'none'}"
        )
    return 0
