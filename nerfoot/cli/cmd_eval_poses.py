"""`nerfoot eval poses DIR TRUTH --json`: a work folder's masks and poses against truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_figures


def register(tree: CommandTree) -> None:
    """Add `nerfoot eval poses`."""
    parser = tree.command(
        "poses",
        _eval_poses,
        help="a work folder's masks and poses against a simulated truth folder",
        group="eval",
    )
    parser.add_argument("work", type=Path, help="work folder of `nerfoot train`")
    parser.add_argument("truth", type=Path, help="the capture's truth/ folder (or the capture)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _eval_poses(args: argparse.Namespace) -> int:
    from trainer.poses.evaluate import evaluate_poses  # noqa: PLC0415 (import-light CLI)

    result = evaluate_poses(args.work, args.truth)
    emit_figures(result, args.json)
    return 0
