"""`nerfoot soak`: closed loop on simulated streams for a while, with optional faults.

With `--bundle`, the soak a user runs: the bundle's gateway as a process of its own, the
simulated room and the robot's receiver in another, a zenoh router between them, faults of
every kind on a seeded schedule (docs/soak.md). Without it, the synthetic colour world in
one process (fast tests, `nerfoot bench edge`).
"""

from __future__ import annotations

import argparse
import logging
import random
import time
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError

log = logging.getLogger(__name__)

_FAULT_PERIOD_S = 3.0
_FAULT_S = 0.6


def _soak(args: argparse.Namespace) -> int:
    if args.bundle is not None:
        return _soak_bundle(args)
    from edge_runtime.synthetic.closedloop import ClosedLoop  # noqa: PLC0415

    rng = random.Random(args.seed)
    loop = ClosedLoop(
        cameras=args.cameras, fps=args.fps, footprint=args.footprint, http_port=args.http
    )
    faults = 0
    with loop.running():
        world = loop.world
        assert world is not None
        t0 = time.monotonic()
        end = t0 + args.seconds
        kinds = ["hidden", "faint", "frozen"]
        while time.monotonic() < end:
            time.sleep(min(_FAULT_PERIOD_S, max(0.0, end - time.monotonic())))
            if not args.faults or time.monotonic() >= end:
                continue
            rid = f"r{rng.randrange(args.cameras)}"
            kind = kinds[faults % len(kinds)]
            faults += 1
            log.info("fault %d: %s (%s)", faults, kind, rid)
            if kind == "frozen":
                world.frozen.set()
            else:
                getattr(world, kind).add(rid)
            time.sleep(_FAULT_S)
            world.frozen.clear()
            world.hidden.discard(rid)
            world.faint.discard(rid)
        report = loop.report(time.monotonic() - t0)
    watchdog = sum(s.get("watchdog", 0) for s in report["robot_setpoints"].values())
    report.update({"seconds": args.seconds, "faults_injected": faults, "watchdog_stops": watchdog})
    ok = report["max_off_floor_m2"] < 1e-3 and watchdog == 0
    report["ok"] = ok
    if args.json:
        emit_json(report)
    else:
        print(f"soak {'ok' if ok else 'FAILED'}: {report}")
    return 0 if ok else 1


def _soak_bundle(args: argparse.Namespace) -> int:
    """The soak on a real bundle (nerfoot.site.soak); exit 0 only when `ok`."""
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415
    from nerfoot.site.soak.harness import SoakOptions  # noqa: PLC0415
    from nerfoot.site.soak.schedule import soak  # noqa: PLC0415

    if args.robot is None:
        raise InputError("a soak on a bundle needs the robot (husky or a URDF)", field="--robot")
    load_bundle(args.bundle)  # a bad bundle refused here, before any process starts
    options = SoakOptions(
        bundle=args.bundle,
        robot=args.robot,
        world=args.world,
        cameras=args.camera or ["cam1"],
        seed=args.seed,
        http_port=args.http or 0,
        logs=args.logs,
        margin_m=args.margin,
    )
    report = soak(options, args.seconds, args.faults)
    if args.json:
        emit_json(report)
    else:
        print(f"soak {'ok' if report['ok'] else 'FAILED'}: {report}")
    return 0 if report["ok"] else 1


def register(tree: CommandTree) -> None:
    """Add `nerfoot soak`."""
    p = tree.command(
        "soak",
        _soak,
        help="closed-loop soak on simulated streams: robots patrol, faults injected; "
        "fails if a footprint leaves the floor or a robot's watchdog had to stop it",
    )
    p.add_argument("--cameras", type=int, default=2, help="simulated cameras (one robot each)")
    p.add_argument("--fps", type=float, default=15.0, help="frame rate of each stream")
    p.add_argument("--seconds", type=float, default=60.0, help="how long to run")
    p.add_argument(
        "--faults",
        action="store_true",
        help="every 3 s: a stall, a lost or a faint robot; with --bundle every 5 s one of "
        "ten kinds (frozen, disconnected, black, garbage, occluded, link cut, gateway kill, "
        "receiver restart, CPU burst, clock step)",
    )
    p.add_argument("--footprint", choices=["footprint", "box"], default="footprint")
    p.add_argument("--seed", type=int, default=0, help="seed of which robot gets each fault")
    p.add_argument(
        "--http",
        type=int,
        default=None,
        metavar="PORT",
        help="serve the live view, /status and /metrics on 127.0.0.1:PORT while soaking",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument(
        "--bundle",
        type=Path,
        default=None,
        help="soak this bundle's gateway as a process in the simulated room (docs/soak.md)",
    )
    p.add_argument("--robot", default=None, help="with --bundle: husky or a URDF path")
    p.add_argument("--world", type=Path, default=None, help="with --bundle: world TOML")
    p.add_argument(
        "--camera",
        action="append",
        default=None,
        metavar="NAME",
        help="with --bundle: a world camera the gateway watches (repeatable; default cam1)",
    )
    p.add_argument(
        "--logs",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --bundle: copy the router's, world's and gateway's logs into DIR",
    )
    p.add_argument(
        "--margin",
        type=float,
        default=None,
        metavar="M",
        help="with --bundle: the gateway planner's margin, m (default: the config's 0.02; "
        "issue 31's measurement used 0.04, docs/reach.md)",
    )
