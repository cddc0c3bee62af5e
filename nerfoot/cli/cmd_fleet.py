"""`nerfoot fleet status`: every gateway, camera and robot on the zenoh network.

One look (edge_runtime/fleet.py): the liveliness tokens under `nerfoot/**` and every
gateway's status queryable, answered within `--seconds`. Tables for people (rich), one
JSON object with `--json` (keys in docs/site.md, "Fleet view"). Exit 0 when at least one
gateway answered, 1 otherwise (nothing reachable, or only tokens whose gateways did not
answer in time).
"""

from __future__ import annotations

import argparse
import logging
import math
from typing import TYPE_CHECKING

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.cli.zenoh_args import add_zenoh_group, zenoh_session_config
from nerfoot.errors import InputError

if TYPE_CHECKING:
    from rich.table import Table

    from edge_runtime.fleet import FleetView, Latency, RobotView

log = logging.getLogger(__name__)

EXIT_FAILURE = 1


def register(tree: CommandTree) -> None:
    """Add `fleet status`."""
    status = tree.command(
        "status",
        run_status,
        group="fleet",
        help="list every gateway, camera and robot on the zenoh network, with state, lease "
        "holder, last stop, fps and latency",
    )
    add_zenoh_group(status)
    status.add_argument(
        "--seconds",
        type=float,
        default=2.0,
        help="wait at most this long for the answers (s); it ends sooner once all are in",
    )
    status.add_argument("--json", action="store_true", help="print one JSON object")


def run_status(args: argparse.Namespace) -> int:
    """Take one look at the network and show it."""
    import zenoh  # noqa: PLC0415

    from edge_runtime.fleet import fleet_view, gather  # noqa: PLC0415

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise InputError("must be a positive number of seconds", field="--seconds")
    config = zenoh_session_config(args)
    try:
        with zenoh.open(config) as session:
            gathered = gather(session, args.seconds)
    except zenoh.ZError as exc:
        log.error("zenoh: %s", exc)
        return EXIT_FAILURE
    view = fleet_view(gathered)
    for error in view.errors:
        log.warning("%s", error)
    if args.json:
        emit_json(view.model_dump(mode="json"))
    else:
        from rich.console import Console  # noqa: PLC0415

        console = Console()
        for table in tables(view):
            console.print(table)
    answered = [g for g in view.gateways if g.state != "no_answer"]
    if not answered:
        log.error("no gateway answered within %.1f s", args.seconds)
        return EXIT_FAILURE
    return 0


def tables(view: FleetView) -> list[Table]:
    """The view as tables: gateways, cameras, robots (a row per gateway's view of a robot);
    an empty one is left out."""
    from rich.table import Table  # noqa: PLC0415

    gateways = Table(title="gateways", title_justify="left")
    for column in ("gateway", "state", "uptime", "bundle", "cameras", "robots"):
        gateways.add_column(column)
    for g in view.gateways:
        gateways.add_row(
            g.gateway,
            g.state,
            _number(g.uptime_s, "{:.0f} s"),
            g.bundle_error or (g.bundle_sha256 or "-")[:12],
            ", ".join(g.cameras) or "-",
            ", ".join(g.robots) or "-",
        )
    cameras = Table(title="cameras", title_justify="left")
    for column in ("gateway", "camera", "state", "fps", "last frame", "drops"):
        cameras.add_column(column)
    for c in view.cameras:
        cameras.add_row(
            c.gateway,
            c.camera,
            c.state,
            f"{c.fps:.1f}",
            _number(c.last_frame_age_ms, "{:.0f} ms ago"),
            str(c.drops),
        )
    robots = Table(title="robots", title_justify="left")
    columns = ["robot", "gateway", "state", "lease", "holder", "last stop", "camera", "pose"]
    for column in (*columns, "fps", "frame->cmd p50/p99", "unacked", "links"):
        robots.add_column(column)
    for r in view.robots:
        holder = r.lease_holder or (f"session {r.lease_session}" if r.lease_session else "-")
        shown: list[RobotView | None] = [*r.views] or [None]
        for i, v in enumerate(shown):
            first = i == 0
            robots.add_row(
                r.robot if first else "",
                *_robot_cells(v, holder if first else ""),
                str(len(r.links)) if first else "",
                end_section=i == len(shown) - 1,
            )
    return [table for table in (gateways, cameras, robots) if table.row_count]


def _robot_cells(v: RobotView | None, holder: str) -> list[str]:
    """The cells of one gateway's view of a robot, from gateway to unacked."""
    if v is None:  # only a link token: no gateway answered for it
        return ["-", "no answer", "-", holder, "-", "-", "-", "-", "-", "-"]
    state = v.state if v.stopped is None or v.state == "estop" else f"stopped: {v.stopped}"
    last = "-"
    if v.last_stop is not None:
        last = f"{v.last_stop.reason} ({v.last_stop.age_s:.0f} s ago)"
    lease = "-" if v.lease is None else (v.lease.state or ("held" if v.lease.held else "-"))
    return [
        v.gateway,
        state,
        lease,
        holder,
        last,
        v.camera or "-",
        "-" if v.pose is None else f"{v.pose.x:.2f}, {v.pose.y:.2f}, {v.pose.yaw:.2f}",
        _number(v.fps, "{:.1f}"),
        _latency(v.frame_to_command_ms),
        _number(v.unacked_ms, "{:.0f} ms"),
    ]


def _latency(latency: Latency | None) -> str:
    return "-" if latency is None else f"{latency.p50:.1f}/{latency.p99:.1f} ms"


def _number(value: float | None, fmt: str) -> str:
    return "-" if value is None else fmt.format(value)
