"""`nerfoot experiment robots --count N [--seed S]`: the trainer on generated robots."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json, seed_number


def register(tree: CommandTree) -> None:
    """Add `nerfoot experiment robots`."""
    parser = tree.command(
        "robots",
        _robots,
        group="experiment",
        help="the whole trainer on generated robots (nerfoot sim robot), every target per "
        "robot, pass rates of the tuning and held-out seeds apart",
        description=(
            "Robots SEED .. SEED+COUNT-1 are generated, captured by a camera at a height and "
            "distance drawn from their seed, trained and scored against the simulator's "
            "truth. Seeds from 1000 on are held out: report them, never tune on them. "
            "Resumable: a robot with a row in OUT is not run again."
        ),
    )
    parser.add_argument("--count", type=int, required=True, help="how many robots")
    parser.add_argument("--seed", type=seed_number, default=0, help="the first robot's seed")
    parser.add_argument(
        "--out", type=Path, default=Path("experiment-robots"), help="folder for rows and table"
    )
    parser.add_argument("--profile", default="quick", choices=("quick", "full"))
    parser.add_argument(
        "--until", default="bundle", metavar="STAGE", help="last trainer stage (time: bundle)"
    )
    parser.add_argument("--frames", type=int, default=150, help="frames per capture")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def _robots(args: argparse.Namespace) -> int:
    from nerfoot.errors import InputError  # noqa: PLC0415
    from trainer.experiments.robots import run_robots  # noqa: PLC0415 (torch on demand)

    if args.count < 1:
        raise InputError("must be at least 1", field="--count")
    report = run_robots(
        args.count, args.seed, args.out, profile=args.profile, until=args.until, frames=args.frames
    )
    if args.json:
        emit_json(report)
    else:
        print((args.out / "table.md").read_text(), end="")
    return 0
