"""`nerfoot bench site`: G gateway processes, C synthetic cameras and R robot receivers on
one zenoh network on 127.0.0.1 (docs/site.md, "Scale")."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from pydantic import ValidationError

from nerfoot.cli.tree import CommandTree, emit_json, seed_number
from nerfoot.errors import InputError

log = logging.getLogger(__name__)


_OPTIONS = {"warmup_s": "--warmup"}
"""SiteBenchOptions fields whose option has another name (the rest: `--<field>`)."""


def _bench(args: argparse.Namespace) -> int:
    from nerfoot.site.bench.rig import SiteBench, SiteBenchOptions  # noqa: PLC0415

    try:
        options = SiteBenchOptions(
            gateways=args.gateways,
            cameras=args.cameras,
            robots=args.robots,
            seconds=args.seconds,
            fps=args.fps,
            warmup_s=args.warmup,
            seed=args.seed,
            logs=args.logs,
        )
    except ValidationError as exc:
        error = exc.errors()[0]
        field = _OPTIONS.get(str(error["loc"][0]), "--" + str(error["loc"][0]))
        raise InputError(f"{error['input']}: {error['msg']}", field=field) from None
    bench = SiteBench(options)
    try:
        with bench.running():
            report = bench.measure()
    except RuntimeError as exc:  # a process that did not start: its log's last lines
        log.error("bench site: %s", exc)
        return 1
    for name, gw in report["per_gateway"].items():
        f2c = gw["frame_to_command_ms"]
        log.info("%s: frame-to-command p50 %s ms p99 %s ms", name, f2c["p50"], f2c["p99"])
    if args.json:
        emit_json(report)
    else:
        for name, gw in report["per_gateway"].items():
            f2c = gw["frame_to_command_ms"]
            print(
                f"{name} {','.join(gw['cameras'])}: frame-to-command p50={f2c['p50']} ms "
                f"p99={f2c['p99']} ms n={f2c['n']} cpu={gw['cpu_pct_of_one_core']} %"
            )
        for rid, robot in report["per_robot"].items():
            print(
                f"{rid} seen by {','.join(robot['seen_by'])}: handovers={robot['handovers']} "
                f"{robot['traffic']['msgs_per_s']} msg/s {robot['traffic']['bytes_per_s']} B/s"
            )
        print(f"cpu total {report['cpu_pct_of_one_core']['total']} % of one core")
    return 0


def register(tree: CommandTree) -> None:
    """Add `nerfoot bench site`."""
    p = tree.command(
        "site",
        _bench,
        help="site benchmark: gateway processes, synthetic cameras and robot receivers on one "
        "zenoh router on 127.0.0.1; frame-to-command per gateway, lease handovers, zenoh "
        "traffic per robot, CPU per process",
        group="bench",
    )
    p.add_argument("--gateways", type=int, default=2, help="gateway processes")
    p.add_argument("--cameras", type=int, default=2, help="cameras, split over the gateways")
    p.add_argument("--robots", type=int, default=1, help="robot receiver processes")
    p.add_argument("--seconds", type=float, default=10.0, help="measured time (after warm-up)")
    p.add_argument("--warmup", type=float, default=2.0, help="seconds run before measuring")
    p.add_argument("--fps", type=float, default=15.0, help="each camera's frame rate")
    p.add_argument("--seed", type=seed_number, default=0, help="where each recording starts")
    p.add_argument("--logs", type=Path, help="copy every process's log into this folder")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
