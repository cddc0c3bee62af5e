"""`nerfoot demo --out DIR`: the whole offline pipeline, end to end, in one command.

A simulated calibration capture, a simulated evaluation set (another seed) and a contact
sheet picture of both with their ground truth drawn in; then `nerfoot train --profile
quick` on the capture and `nerfoot eval segmenter` of the bundle on the set, and where the
training report is.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from nerfoot.cli.tree import CommandTree, emit_json

log = logging.getLogger(__name__)


def register(tree: CommandTree) -> None:
    """Add `nerfoot demo`."""
    parser = tree.command(
        "demo",
        _demo,
        help="run the offline pipeline end to end on a simulated Husky and say what was made",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for everything made")
    parser.add_argument("--robot", default="husky", help="'husky' or a path to a URDF")
    parser.add_argument("--seed", type=int, default=1, help="random seed")
    parser.add_argument("--frames", type=int, default=150, help="capture frames")
    parser.add_argument("--count", type=int, default=200, help="evaluation images")
    parser.add_argument(
        "--no-train", action="store_true", help="only the simulated data (skip train and eval)"
    )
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
    made: dict[str, Any] = {
        "capture": {"path": str(out / "capture"), **capture},
        "evalset": {"path": str(out / "evalset"), **evalset},
        "contact_sheet": str(sheet),
    }
    if not args.no_train:
        made.update(_train_and_evaluate(out))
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
    if not args.no_train:
        seg = made["eval_segmenter"]
        print(f"  work/       nerfoot train --profile quick ({made['train_seconds']:.0f} s)")
        print(f"  work/bundle/  the model bundle; report: {made['report']}")
        for p in ("fp32", "int8"):
            r = seg[p]
            print(
                f"  eval segmenter {p}: CCR {r['ccr_mean']:.3f}, IoU {r['iou_mean']:.3f}, "
                f"failures {r['failures']}/{seg['n']}, {r['ms_median']:.2f} ms median"
            )
        print(f"  bounding-box baseline: CCR {seg['box_baseline']['ccr_mean']:.3f}")
    return 0


def _train_and_evaluate(out: Path) -> dict[str, Any]:
    """`nerfoot train --profile quick` on the capture, then `eval segmenter` on the set."""
    from nerfoot.atomic import write_json  # noqa: PLC0415
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415
    from nerfoot.formats.evalset import load_evalset  # noqa: PLC0415
    from trainer.pipeline.runner import run_pipeline  # noqa: PLC0415 (torch on demand)
    from trainer.segmenter.evaluate import evaluate_bundle  # noqa: PLC0415

    summary = run_pipeline(out / "capture", out / "work", until="bundle", profile="quick")
    write_json(out / "train_summary.json", summary.to_json())
    result = evaluate_bundle(load_bundle(out / "work" / "bundle"), load_evalset(out / "evalset"))
    write_json(out / "eval_segmenter.json", result)
    result.pop("per_image", None)
    return {
        "work": str(out / "work"),
        "train_seconds": summary.seconds,
        "report": str(out / "work" / "bundle" / "report" / "index.html"),
        "eval_segmenter": result,
    }
