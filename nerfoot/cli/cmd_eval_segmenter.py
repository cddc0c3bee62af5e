"""`nerfoot eval segmenter BUNDLE EVALSET --json`: footprint quality of a bundle's models."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)


def register(tree: CommandTree) -> None:
    """Add `nerfoot eval segmenter`."""
    parser = tree.command(
        "segmenter",
        _eval,
        group="eval",
        help="CCR, IoU, failures and latency of a bundle's fp32 and int8 models on an image set",
        description=(
            "Run the bundle's segmenters (onnxruntime) on every image of a nerfoot-evalset/1 "
            "folder and compare the predicted footprint masks with the true ones (SPEC metrics). "
            "Also prints box_baseline: the robot's image bounding box used as the mask."
        ),
    )
    parser.add_argument("bundle", type=Path, help="bundle folder (nerfoot-bundle/1 or /2)")
    parser.add_argument("evalset", type=Path, help="evaluation set folder (nerfoot-evalset/1)")
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument(
        "--precision", choices=("both", "fp32", "int8"), default="both", help="models to run"
    )
    parser.add_argument("--per-image", action="store_true", help="include per-image CCRs")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _eval(args: argparse.Namespace) -> int:
    # heavy imports inside the handler: the CLI must start without onnxruntime loaded
    from nerfoot.formats.bundle import Precision, load_bundle  # noqa: PLC0415
    from nerfoot.formats.evalset import load_evalset  # noqa: PLC0415
    from trainer.segmenter.evaluate import evaluate_bundle  # noqa: PLC0415

    precisions: tuple[Precision, ...] = (
        ("fp32", "int8") if args.precision == "both" else (args.precision,)
    )
    bundle = load_bundle(args.bundle, precisions=precisions)
    evalset = load_evalset(args.evalset)
    result = evaluate_bundle(bundle, evalset, precisions, threads=args.threads)
    if not args.per_image:
        result.pop("per_image", None)
    if args.json:
        emit_json(result)
        return 0
    for p in precisions:
        r = result[p]
        print(
            f"{p}: CCR {r['ccr_mean']:.4f}  IoU {r['iou_mean']:.4f}  failures {r['failures']}"
            f"/{result['n']}  {r['ms_median']:.2f} ms median ({args.threads} threads)"
        )
        buckets = "  ".join(
            f"{name} px: {b['ccr_mean']:.3f} (n {b['n']})" for name, b in r["by_size"].items()
        )
        print(f"  area ratio {r['area_ratio_median']:.3f} median; CCR by size: {buckets}")
        if "by_visibility" in r:
            seen = "  ".join(
                f"{name}: {b['ccr_mean']:.3f} (n {b['n']})"
                for name, b in r["by_visibility"].items()
            )
            print(f"  CCR by visible fraction of the robot: {seen}")
    for p in precisions if "crops" in result else ():
        r = result["crops"][p]
        print(
            f"crops {p}: CCR {r['ccr_mean']:.4f}  IoU {r['iou_mean']:.4f}  failures "
            f"{r['failures']}/{result['n']}  {r['ms_median']:.2f} ms median (window around "
            f"the true pose +-{result['crops']['slack_m']} m)"
        )
    print(f"box baseline: CCR {result['box_baseline']['ccr_mean']:.4f}")
    return 0
