"""`nerfoot train CAPTURE --work DIR [--until STAGE] [--profile quick|full] [--set STAGE=JSON]
[--json]`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError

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
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="STAGE=JSON",
        help="settings of a stage over its profile's, e.g. footprint='{\"cell_m\": 0.002}' "
        "(repeatable; checked before any stage runs)",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _overrides(items: list[str]) -> dict[str, dict[str, Any]]:
    """`--set STAGE=JSON` items as stage -> settings (a stage's later items on top)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        stage, sep, text = item.partition("=")
        try:
            obj = json.loads(text) if sep else None
        except ValueError as exc:
            raise InputError(f"{stage}: not JSON ({exc})", field="--set") from None
        if not isinstance(obj, dict):
            raise InputError(f"{item!r} is not STAGE=JSON with a JSON object", field="--set")
        out[stage] = {**out.get(stage, {}), **obj}
    return out


def _train(args: argparse.Namespace) -> int:
    from trainer.pipeline.runner import run_pipeline  # noqa: PLC0415 (keeps the CLI import-light)

    summary = run_pipeline(
        args.capture,
        args.work,
        until=args.until,
        profile=args.profile,
        overrides=_overrides(args.set),
    )
    if args.json:
        emit_json(summary.to_json())
    return 0
