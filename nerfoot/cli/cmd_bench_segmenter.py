"""`nerfoot bench segmenter BUNDLE --json`: fp32 vs int8 latency of a bundle's models."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot bench segmenter`."""
    parser = tree.command(
        "segmenter",
        _bench,
        group="bench",
        help="latency of a bundle's fp32 and int8 segmenters in onnxruntime",
        description=(
            "Median and p99 milliseconds per call (batch 1, after warm-up) of the bundle's fp32 "
            "and int8 models, run call by call in turn so both see the same CPU load."
        ),
    )
    parser.add_argument("bundle", type=Path, help="bundle folder (nerfoot-bundle/1 or /2)")
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument("--runs", type=int, default=300, help="timed calls per model")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _bench(args: argparse.Namespace) -> int:
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415 (keeps the CLI import-light)
    from trainer.segmenter.bench import compare_latency  # noqa: PLC0415

    bundle = load_bundle(args.bundle)
    result = compare_latency(
        {p: bundle.model_path(p) for p in ("fp32", "int8")}, threads=args.threads, runs=args.runs
    )
    spec = bundle.spec.model.input
    out = {
        "input": {"width": spec.width, "height": spec.height},
        "threads": args.threads,
        **result,
        "int8_speedup": result["fp32"]["ms_median"] / max(result["int8"]["ms_median"], 1e-9),
    }
    if args.json:
        emit_json(out)
    else:
        for p in ("fp32", "int8"):
            print(f"{p}: {result[p]['ms_median']:.2f} ms median, {result[p]['ms_p99']:.2f} ms p99")
    return 0
