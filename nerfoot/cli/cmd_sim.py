"""`nerfoot sim capture`, `sim chessboard` and `sim evalset`: simulated captures, lens
calibration views and evaluation sets."""

from __future__ import annotations

import argparse
import logging

from nerfoot.cli.tree import CommandTree, board_corners, emit_json, resolution, seed_number
from nerfoot.errors import InputError

log = logging.getLogger(__name__)


def _dist(text: str) -> tuple[float, float, float, float, float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError("expected numbers: k1,k2,p1,p2,k3") from None
    if not 1 <= len(values) <= 5:
        raise argparse.ArgumentTypeError("expected 1 to 5 numbers: k1,k2,p1,p2,k3")
    values += [0.0] * (5 - len(values))
    return (values[0], values[1], values[2], values[3], values[4])


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="husky", help="'husky' or a path to your robot's URDF")
    _world_options(parser)


def _world_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="folder to write (replaced if it exists)")
    parser.add_argument(
        "--seed", type=seed_number, default=0, help="random seed: same seed, same output"
    )
    parser.add_argument("--world", default=None, help="world TOML file (default: the shipped room)")
    parser.add_argument("--camera", default=None, help="camera of the world (default: its first)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _lens_options(parser: argparse.ArgumentParser) -> None:
    """The camera's image and lens, overriding the world's."""
    parser.add_argument("--fov", type=float, help="horizontal field of view, degrees")
    parser.add_argument("--resolution", type=resolution, help="image size WIDTHxHEIGHT")
    parser.add_argument(
        "--dist",
        type=_dist,
        help="lens distortion k1,k2,p1,p2,k3 (OpenCV model); negatives as --dist=-0.2,0.05",
    )


def _capture(args: argparse.Namespace) -> int:
    from nerfoot.sim.capture import Placement, generate_capture  # noqa: PLC0415 (pybullet on demand)

    width, height = args.resolution if args.resolution else (None, None)
    placement = Placement(
        distance_m=args.distance,
        height_m=args.cam_height,
        azimuth_deg=args.azimuth,
        look_height_m=args.look_height,
        hfov_deg=args.fov,
        width=width,
        height=height,
        dist=args.dist,
    )
    summary = generate_capture(
        args.out,
        robot=args.robot,
        world=args.world,
        camera=args.camera,
        frames=args.frames,
        spins=args.spins,
        seed=args.seed,
        placement=placement,
        scale=args.scale,
        walkers=args.walker,
    )
    _report(args, summary, f"capture: {summary['frames']} frames, {summary['boxes']} boxes")
    return 0


def _evalset(args: argparse.Namespace) -> int:
    from nerfoot.sim.evalset import generate_evalset  # noqa: PLC0415 (pybullet on demand)

    if args.count < 1:
        raise InputError("must be at least 1", field="--count")
    summary = generate_evalset(
        args.out,
        robot=args.robot,
        world=args.world,
        camera=args.camera,
        count=args.count,
        seed=args.seed,
        occluders=args.occluders,
    )
    _report(args, summary, f"evalset: {summary['count']} images")
    return 0


def _chessboard(args: argparse.Namespace) -> int:
    from nerfoot.geometry.board import ChessBoard  # noqa: PLC0415 (pybullet on demand)
    from nerfoot.sim.capture import Placement  # noqa: PLC0415
    from nerfoot.sim.chessboard import ChessboardViews, generate_chessboard  # noqa: PLC0415

    if args.square_mm <= 0:
        raise InputError("must be positive", field="--square-mm")
    if not 0.0 <= args.max_tilt <= 70.0:
        raise InputError("must be between 0 and 70 degrees", field="--max-tilt")
    width, height = args.resolution if args.resolution else (None, None)
    summary = generate_chessboard(
        args.out,
        board=ChessBoard(args.board[0], args.board[1], args.square_mm / 1000.0),
        count=args.count,
        seed=args.seed,
        world=args.world,
        camera=args.camera,
        placement=Placement(hfov_deg=args.fov, width=width, height=height, dist=args.dist),
        views=ChessboardViews(max_tilt_deg=args.max_tilt),
    )
    _report(args, summary, f"chessboard: {summary['views']} views")
    return 0


def _report(args: argparse.Namespace, summary: dict[str, object], what: str) -> None:
    if args.json:
        emit_json(summary)
    else:
        print(f"wrote {args.out} ({what}, {summary['seconds']:.1f} s)")


def register(tree: CommandTree) -> None:
    """Add `sim capture`, `sim chessboard` and `sim evalset`."""
    cap = tree.command(
        "capture",
        _capture,
        help="simulated calibration capture (robot spinning in place) with truth/",
        group="sim",
    )
    _common(cap)
    cap.add_argument("--frames", type=int, default=150, help="number of frames")
    cap.add_argument("--spins", type=float, default=1.0, help="turns the robot makes")
    cap.add_argument(
        "--distance", type=float, help="camera's horizontal distance from the spin spot, m"
    )
    cap.add_argument("--cam-height", type=float, help="camera height above the floor, m")
    cap.add_argument(
        "--azimuth", type=float, help="direction spot->camera, degrees CCW from world x"
    )
    cap.add_argument("--look-height", type=float, help="height of the point the camera aims at, m")
    _lens_options(cap)
    cap.add_argument(
        "--walker",
        type=int,
        default=0,
        help="people who walk through the view during parts of the clip (truth/walkers.json)",
    )
    cap.add_argument(
        "--scale",
        choices=["camera_height", "robot_length"],
        default="camera_height",
        help="which metric scale capture.json gives",
    )
    board = tree.command(
        "chessboard",
        _chessboard,
        help="simulated chessboard views through a world camera's lens, for lens calibrate",
        group="sim",
    )
    _world_options(board)
    _lens_options(board)
    board.add_argument(
        "--board", type=board_corners, default=(9, 6), help="inner corners COLSxROWS"
    )
    board.add_argument("--square-mm", type=float, default=30.0, help="side of a square, mm")
    board.add_argument("--count", type=int, default=20, help="number of views")
    board.add_argument(
        "--max-tilt",
        type=float,
        default=50.0,
        help="largest tilt of the board, degrees (0: all fronto-parallel)",
    )
    ev = tree.command(
        "evalset",
        _evalset,
        help="simulated evaluation image set (robot at random free places) with footprint masks",
        group="sim",
    )
    _common(ev)
    ev.add_argument("--count", type=int, default=200, help="number of images")
    ev.add_argument(
        "--occluders",
        type=int,
        default=0,
        help="up to this many people stand in front of the robot in half the images "
        "(items then carry visible_fraction)",
    )
