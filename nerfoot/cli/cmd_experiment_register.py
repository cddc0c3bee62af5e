"""`nerfoot experiment register --out DIR [--seeds 0,1,2] [--bundle DIR --robot URDF] --json`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot experiment register`."""
    parser = tree.command(
        "register",
        _register,
        help="site registration on the real path, judged by the simulator's truth",
        description=(
            "Per seed: the robot carried along a random path through the overlap of two "
            "cameras of the simulated room, tracked from the rendered frames by the gateway "
            "daemon, its poses logged by the daemon's track_log, `nerfoot site register` "
            "run on that log, and the registered transform between the two cameras' floor "
            "frames compared with the truth carried through each camera's calibration. "
            "The same two cameras are registered from ArUco markers of a random layout drawn "
            "into their pictures too. Without --bundle, the stand-in slab and its truth "
            "bundle are written first."
        ),
        group="experiment",
    )
    parser.add_argument("--out", type=Path, required=True, help="a new folder for the runs")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated world and path seeds")
    parser.add_argument("--seconds", type=float, default=40.0, help="drive length per seed, s")
    parser.add_argument("--cameras", default="cam1,cam2", help="the two cameras: reference,other")
    parser.add_argument("--bundle", type=Path, help="bundle folder (default: the stand-in's)")
    parser.add_argument("--robot", help="with --bundle: the robot's URDF (or husky)")
    parser.add_argument(
        "--thickness-m",
        type=float,
        default=None,
        help="without --bundle: the stand-in slab's thickness (default: the tests' 0.02)",
    )
    parser.add_argument("--world", type=Path, default=None, help="world TOML (default: shipped)")
    parser.add_argument(
        "--handover-s",
        type=float,
        default=0.0,
        help="then drive the path again this long with the daemon on the registered site, "
        "and measure the robot's site pose across handovers (0: not)",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _register(args: argparse.Namespace) -> int:
    from nerfoot.cli.tree import emit_figures  # noqa: PLC0415
    from nerfoot.errors import InputError  # noqa: PLC0415
    from nerfoot.site.registration import registration_drive  # noqa: PLC0415  (pybullet)
    from nerfoot.site.standin import SLAB_THICKNESS_M, write_standin  # noqa: PLC0415

    if (args.bundle is None) != (args.robot is None):
        raise InputError("give --bundle and --robot together, or neither", field="--bundle")
    if args.out.exists() and any(args.out.iterdir()):
        raise InputError("is not empty: give a new folder", path=args.out)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        raise InputError("expected comma-separated whole numbers", field="--seeds") from None
    cameras = tuple(args.cameras.split(","))
    if len(cameras) != 2:
        raise InputError("expected two camera names, e.g. cam1,cam2", field="--cameras")
    bundle, robot = args.bundle, args.robot
    if bundle is None:
        thickness = args.thickness_m or SLAB_THICKNESS_M
        urdf, made = write_standin(args.out / "standin", args.world, thickness)
        bundle, robot = made.root, str(urdf)
    runs: dict[str, Any] = {}
    for seed in seeds:
        result = registration_drive(
            bundle,
            robot,
            args.out / f"seed-{seed}",
            cameras=(cameras[0], cameras[1]),
            seed=seed,
            seconds=args.seconds,
            world_path=args.world,
            handover_s=args.handover_s,
        )
        entry = result.registration.registered.get(cameras[1])
        runs[str(seed)] = {
            "error_m": result.error_m,
            "error_deg": result.error_deg,
            "overlap_error_m": result.overlap_error_m,
            "pose_errors": result.pose_errors,
            "residuals": None
            if entry is None or entry.residuals is None
            else entry.residuals.model_dump(),
            "records": result.records,
            "markers": result.markers,
            "handover": None if result.handover is None else result.handover.to_json(),
        }
    figures = {
        "max_error_m": max(r["error_m"] for r in runs.values()),
        "max_error_deg": max(r["error_deg"] for r in runs.values()),
        "runs": runs,
    }
    if args.json:
        emit_json(figures)
    else:
        emit_figures({k: v for k, v in figures.items() if k != "runs"}, as_json=False)
        for name, run in runs.items():
            print(
                f"seed {name}: {run['error_m'] * 100:.2f} cm, {run['error_deg']:.3f} deg "
                f"(overlap {run['overlap_error_m'] * 100:.2f} cm, {run['records']} records)"
            )
    return 0
