"""`nerfoot site register --config FILE (--tracks LOG... | --markers TOML --picture CAM=FILE)`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def _picture(text: str) -> tuple[str, Path]:
    """An argparse type: `CAMERA=FILE`."""
    camera, sep, path = text.partition("=")
    if not sep or not camera or not path:
        raise argparse.ArgumentTypeError("expected CAMERA=FILE, e.g. cam1=cam1.png")
    return camera, Path(path)


def register(tree: CommandTree) -> None:
    """Add `nerfoot site register`."""
    parser = tree.command(
        "register",
        _register,
        help="put each camera's floor frame in the site frame (site.toml beside the config)",
        description=(
            "Find where each camera's floor frame lies in the one site frame and write it "
            "into the site file (default: the config's `site`, else site.toml beside it; "
            "entries registered now replace those of the same cameras, the others stay). With "
            "--tracks: from the robot as overlapping cameras saw it at the same time "
            "(the daemon's track_log), each overlap fitted as a rigid 2D transform (RANSAC, "
            "then least squares) and every camera chained to the reference through the "
            "overlaps. With --markers: from ArUco floor markers at known site positions in "
            "one picture per camera, through the bundle's calibration. Exit 0 when every "
            "camera asked about was registered, 1 when some were not (the others are "
            "still written), 2 on bad input. docs/site.md."
        ),
        group="site",
    )
    parser.add_argument("--config", type=Path, required=True, help="gateway config (TOML)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--tracks", type=Path, nargs="+", help="track logs (the daemon's track_log files)"
    )
    source.add_argument("--markers", type=Path, help="marker layout (nerfoot-markers/1 TOML)")
    parser.add_argument(
        "--picture",
        type=_picture,
        action="append",
        default=[],
        metavar="CAMERA=FILE",
        help="with --markers: a picture the camera took of the markers (repeat per camera)",
    )
    parser.add_argument(
        "--reference",
        help="with --tracks: the camera the chain starts from; its site pose is the site "
        "file's if it has one, else the site origin (default: the config's first camera)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="site file (default: the config's `site`, else site.toml beside it)",
    )
    parser.add_argument(
        "--inlier-m",
        type=float,
        help="inlier threshold of the fits, metres (default: 0.05 for tracks, 0.03 for markers)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def _register(args: argparse.Namespace) -> int:
    from edge_runtime.register import run  # noqa: PLC0415  (import-light registration)
    from nerfoot.errors import InputError  # noqa: PLC0415

    if args.inlier_m is not None and not (math.isfinite(args.inlier_m) and args.inlier_m > 0):
        raise InputError("must be a positive number of metres", field="--inlier-m")
    options = {} if args.inlier_m is None else {"threshold_m": args.inlier_m}
    if args.tracks:
        if args.picture:
            raise InputError("pictures go with --markers", field="--picture")
        result = run.from_tracks(
            args.config, args.tracks, reference=args.reference, out=args.out, **options
        )
    else:
        if not args.picture:
            raise InputError("give one --picture CAMERA=FILE per camera", field="--picture")
        if args.reference:
            raise InputError("the markers place every camera: no reference", field="--reference")
        result = run.from_markers(
            args.config, args.markers, dict(args.picture), out=args.out, **options
        )
    result.write()
    if args.json:
        emit_json(result.report())
    else:
        for name, entry in result.registered.items():
            fit = entry.residuals
            figures = (
                ""
                if fit is None
                else f" (rms {fit.rms_m * 100:.1f} cm, max {fit.max_m * 100:.1f} cm, "
                f"{fit.inliers}/{fit.correspondences} inliers)"
            )
            print(
                f"{name}: x {entry.x:.3f} m, y {entry.y:.3f} m, yaw {entry.yaw_deg:.2f} deg "
                f"[{entry.method}]{figures}"
            )
        for name, why in result.unregistered.items():
            print(f"{name}: not registered: {why}", file=sys.stderr)
        if result.registered:
            print(f"wrote {result.path}", file=sys.stderr)
    return 1 if result.unregistered else 0
