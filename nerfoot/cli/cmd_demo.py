"""`nerfoot demo --out DIR`: the whole product, end to end, in one command.

A simulated calibration capture in the room's first camera, a simulated evaluation set
(another seed) and a contact sheet picture of both with their ground truth drawn in; then
`nerfoot train --profile quick` on the capture and `nerfoot eval segmenter` of the bundle
on the set; a capture of the robot spinning in the second camera's view, added to the
bundle by `nerfoot calibrate`; then `nerfoot experiment reach` in each camera (the floor
each controller admits) and, in the first, the trained robot driven by the gateway to goals
near walls with both controllers (its live view served while it drives). The reach maps go
into the training report.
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
    parser.add_argument(
        "--goals", type=int, default=2, help="near-wall goals each controller drives to"
    )
    parser.add_argument(
        "--http", type=int, default=8080, metavar="PORT", help="live view port while driving"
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
        made.update(_second_camera(out, args.robot, args.seed))
        made.update(_drive(out, args.robot, args.seed, args.goals, args.http))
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
        cal = made["calibrate"]
        print(f"  {SECOND}/  second camera's capture, calibrated into the bundle as {cal['name']}")
        for cam, reach in made["reach"].items():
            c = reach["controllers"]
            line = (
                f"  reach/{cam}/  footprint {c['footprint']['admissible_floor_m2']:.2f} m² vs box "
                f"{c['box']['admissible_floor_m2']:.2f} m²: gain {reach['gain_pct']:+.1f} % "
                f"(oracle {reach['oracle_gain_pct']:+.1f} %)"
            )
            if c["footprint"]["goals"] is not None:
                line += "; goals reached " + ", ".join(
                    f"{n} {c[n]['goals_reached']}/{c[n]['goals']} ({c[n]['collisions']} collisions)"
                    for n in ("footprint", "box")
                )
            print(line)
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


FIRST, SECOND = "cam1", "cam2"
"""The shipped room's cameras: training in the first, calibration in the second."""


def _second_camera(out: Path, robot: str, seed: int) -> dict[str, Any]:
    """A capture of the robot spinning in the second camera's view, and `nerfoot calibrate`
    of it into the bundle."""
    from nerfoot.sim.capture import generate_capture  # noqa: PLC0415
    from trainer.calibrate import CalibrateOptions, calibrate  # noqa: PLC0415

    generate_capture(out / SECOND, robot=robot, camera=SECOND, seed=seed + 2)
    result = calibrate(out / SECOND, out / "work" / "bundle", CalibrateOptions(force=True))
    return {"calibrate": result.to_json()}


def _drive(out: Path, robot: str, seed: int, goals: int, http: int) -> dict[str, Any]:
    """`experiment reach` in both cameras, the closed loop in the first (the live view's
    address printed as each controller starts), maps into the training report."""
    from edge_runtime.config import PlannerConfig  # noqa: PLC0415
    from nerfoot.atomic import write_json  # noqa: PLC0415
    from nerfoot.site.reach import (  # noqa: PLC0415
        MEASURED_MARGIN_M,
        add_to_training_report,
        run_reach,
        write_reach_report,
    )
    from nerfoot.site.reach_loop import LoopSettings  # noqa: PLC0415

    bundle = out / "work" / "bundle"
    calibrations = {FIRST: "capture", SECOND: SECOND}
    reach: dict[str, Any] = {}
    for cam in (SECOND, FIRST):
        loop = None
        if cam == FIRST:
            loop = LoopSettings(goals=goals, timeout_s=30.0, stuck_s=8.0, http_port=http)
        result = run_reach(
            bundle,
            robot,
            seed=seed,
            camera=cam,
            calibration=calibrations[cam],
            planner=PlannerConfig(margin_m=MEASURED_MARGIN_M),
            loop=loop,
            on_static=lambda s: print(
                f"reach in {s['camera']}: footprint {s['gain_pct']:+.1f} % floor over box "
                f"(oracle {s['oracle_gain_pct']:+.1f} %)",
                flush=True,
            ),
            on_live=lambda controller, url: print(
                f"driving with the {controller} controller: live view {url}", flush=True
            ),
        )
        paths = write_reach_report(result, out / "reach" / cam)
        add_to_training_report(result, paths["picture"], bundle)
        reach[cam] = result.summary
    write_json(out / "reach.json", reach)
    return {"reach": reach}
