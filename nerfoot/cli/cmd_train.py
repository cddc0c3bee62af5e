"""`nerfoot train CAPTURE --work DIR [--until STAGE] [--profile quick|full] [--json]`."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json

STAGE_NAMES = ("masks", "poses", "nerf", "footprint", "dataset", "segmenter", "bundle")


def register(tree: CommandTree) -> None:
    """Add `nerfoot train`."""
    parser = tree.command(
        "train",
        _train,
        help="the offline pipeline, calibration capture to model bundle; resumable",
        description=(
            "Run the pipeline stages in order on a calibration capture, keeping each stage's "
            "output in the work folder; a stage whose inputs are unchanged is skipped."
        ),
    )
    parser.add_argument("capture", type=Path, help="capture folder (nerfoot-capture/1)")
    parser.add_argument("--work", type=Path, required=True, help="work folder (made if absent)")
    parser.add_argument(
        "--until", default="bundle", metavar="STAGE", help=f"last stage: {', '.join(STAGE_NAMES)}"
    )
    parser.add_argument("--profile", default="quick", choices=("quick", "full"))
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _train(args: argparse.Namespace) -> int:
    from trainer.pipeline.runner import run_pipeline  # noqa: PLC0415 (keeps the CLI import-light)

    summary = run_pipeline(args.capture, args.work, until=args.until, profile=args.profile)
    if args.json:
        emit_json(summary.to_json())
    return 0
