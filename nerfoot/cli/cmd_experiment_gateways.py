"""`nerfoot experiment gateways --json`: two gateways, one robot, the lease judged."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot experiment gateways`."""
    parser = tree.command(
        "gateways",
        _gateways,
        help="two gateway processes, one robot: handovers of the lease and a killed holder",
        description=(
            "The zenoh router, the simulated room (robot, receiver, camera streams) and one "
            "`nerfoot edge run` per gateway as processes: gw1 owns cam1, gw2 cam2. The robot "
            "is driven across the floor both see, from near cam1 to near cam2 and back, "
            "--rounds times; then the gateway commanding it is killed with SIGKILL "
            "mid-drive. Judged from the receiver's applied setpoints (each names the "
            "session that commanded it): who commanded in turn, the time without a valid "
            "command at each handover, contact, the receiver's lease counts; when the robot "
            "stopped after the kill and when the other gateway took over. Without "
            "--bundle, the stand-in slab and its truth bundle are written first."
        ),
        group="experiment",
    )
    parser.add_argument("--rounds", type=int, default=2, help="round trips to drive")
    parser.add_argument("--seed", type=int, default=0, help="seed of the world's sensor noise")
    parser.add_argument("--lease-ms", type=int, default=1000, help="the receiver's lease (ms)")
    parser.add_argument("--bundle", type=Path, help="bundle folder (default: the stand-in's)")
    parser.add_argument("--robot", help="with --bundle: the robot's URDF (or husky)")
    parser.add_argument("--work", type=Path, help="where the stand-in is written (default: temp)")
    parser.add_argument("--logs", type=Path, help="copy the processes' logs here")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _gateways(args: argparse.Namespace) -> int:
    import tempfile  # noqa: PLC0415

    from nerfoot.errors import InputError  # noqa: PLC0415
    from nerfoot.site.gateways import (  # noqa: PLC0415  (pybullet, the daemon)
        NEAR_CAM1,
        NEAR_CAM2,
        GatewaysOptions,
        GatewaysStack,
        drive_rounds,
        kill_holder,
    )
    from nerfoot.site.standin import write_standin  # noqa: PLC0415

    if (args.bundle is None) != (args.robot is None):
        raise InputError("give --bundle and --robot together, or neither", field="--bundle")
    if args.rounds < 1:
        raise InputError("must be at least 1", field="--rounds")
    with tempfile.TemporaryDirectory(prefix="nerfoot-gateways-") as tmp:
        bundle, robot = args.bundle, args.robot
        if bundle is None:
            urdf, made = write_standin((args.work or Path(tmp)) / "standin")
            bundle, robot = made.root, str(urdf)
        options = GatewaysOptions(
            bundle=bundle,
            robot=robot,
            seed=args.seed,
            gateways={"gw1": ["cam1"], "gw2": ["cam2"]},
            points_m=[NEAR_CAM1, NEAR_CAM2],
            lease_ms=args.lease_ms,
            logs=args.logs,
        )
        with GatewaysStack(options).running() as stack:
            figures = {"drive": drive_rounds(stack, args.rounds), "kill": kill_holder(stack)}
    if args.json:
        emit_json(figures)
        return 0
    drive, kill = figures["drive"], figures["kill"]
    gaps = ", ".join(f"{g:.0f}" for g in drive["handover_gaps_ms"]) or "none"
    sys.stdout.write(
        f"legs reached {drive['legs_reached']} of {drive['legs']}; commanded by "
        f"{' -> '.join(drive['holders'])}; without a command at the handovers: {gaps} ms; "
        f"collisions {drive['collisions']}\n"
        f"killed {kill['killed']}: stopped after {kill['stop_after_ms']} ms "
        f"({kill['stop_reason']}), commanded by {kill['taken_by']} after "
        f"{kill['taken_after_ms']} ms\n"
    )
    return 0
