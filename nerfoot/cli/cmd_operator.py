"""`nerfoot estop`, `nerfoot goal` and `nerfoot edge reload`: operator messages to a gateway
over zenoh.

`estop ROBOT` latches an e-stop (signed with `--key`, plain `stop` without: the gateway
honours both); `estop ROBOT --clear --key OPERATOR_KEY` releases it; `goal ROBOT --camera C
--waypoints X,Y ... --key OPERATOR_KEY` sends a goal (`--frame site` instead of `--camera`:
in the site frame, docs/site.md). Clears and goals are signed under the
operator key (drivers/operator.py) and refused by the gateway otherwise. The message is put
once the gateway's subscriber is seen (up to `--wait`); exit 1 when none was seen.

`edge reload --gateway ID --key OPERATOR_KEY` asks gateway ID (its `zenoh.gateway_id`) to
load, verify and swap in the bundle at its `bundle.path`, as SIGHUP does: a signed query,
answered once the reload is done; exit 0 only when the new bundle runs.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path
from typing import Any

from nerfoot.cli.cmd_robot import load_key_arg
from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.cli.zenoh_args import add_zenoh_group, zenoh_session_config
from nerfoot.errors import InputError

log = logging.getLogger(__name__)

EXIT_FAILURE = 1


def add_zenoh_options(parser: argparse.ArgumentParser) -> None:
    """How to reach the gateway's zenoh session: the same options as `nerfoot robot send`."""
    add_zenoh_group(parser)
    parser.add_argument(
        "--wait", type=float, default=2.0, help="wait up to this for the gateway's subscriber (s)"
    )
    parser.add_argument("--json", action="store_true", help="print what was sent as JSON")


def register(tree: CommandTree) -> None:
    """Add `estop` and `goal`."""
    estop = tree.command(
        "estop",
        run_estop,
        help="latch a robot's e-stop through the gateway, or release it (--clear, signed)",
    )
    estop.add_argument("robot", help="robot id")
    estop.add_argument("--clear", action="store_true", help="release the e-stop (needs --key)")
    estop.add_argument("--key", type=Path, help="operator key file (mode 600); signs the message")
    add_zenoh_options(estop)

    goal = tree.command("goal", run_goal, help="send a robot a signed goal through the gateway")
    goal.add_argument("robot", help="robot id")
    goal.add_argument("--camera", help="camera whose floor frame the goal is in")
    goal.add_argument(
        "--frame",
        choices=("camera", "site"),
        default="camera",
        help="site: the waypoints are in the site frame (no --camera); the gateway carries "
        "them into each camera's floor frame through its site file (docs/site.md)",
    )
    goal.add_argument(
        "--waypoints", nargs="+", required=True, metavar="X,Y", help="floor points in metres"
    )
    goal.add_argument("--yaw", type=float, help="heading at the last waypoint (radians)")
    goal.add_argument("--key", type=Path, required=True, help="operator key file (mode 600)")
    add_zenoh_options(goal)

    reload = tree.command(
        "reload",
        run_reload,
        help="make a gateway load, verify and swap in its bundle without a restart (signed)",
        group="edge",
    )
    reload.add_argument(
        "--gateway", default="gateway", help="the gateway's id (its config's zenoh.gateway_id)"
    )
    reload.add_argument("--key", type=Path, required=True, help="operator key file (mode 600)")
    add_zenoh_group(reload)
    reload.add_argument(
        "--timeout",
        type=float,
        default=60.0,
        help="wait this long for the answer (s): loading and warming a bundle up takes seconds",
    )
    reload.add_argument("--json", action="store_true", help="print the gateway's answer as JSON")


def run_estop(args: argparse.Namespace) -> int:
    """Put an e-stop (or a signed clear) on `nerfoot/<robot>/estop`."""
    from drivers.operator import PLAIN_ESTOP, OperatorKind, OperatorSigner  # noqa: PLC0415

    if args.clear and args.key is None:
        raise InputError("releasing an e-stop needs the operator key", field="--key")
    if args.key is None:
        payload, kind = PLAIN_ESTOP, "estop"
    else:
        signer = OperatorSigner(load_key_arg(args.key), _robot_arg(args.robot))
        op = OperatorKind.CLEAR if args.clear else OperatorKind.ESTOP
        payload, kind = signer.sign(op), op.name.lower()
    return _put(args, "estop", payload, kind)


def run_goal(args: argparse.Namespace) -> int:
    """Put a signed goal on `nerfoot/<robot>/goal`."""
    from drivers.errors import CommandError  # noqa: PLC0415
    from drivers.operator import OperatorSigner  # noqa: PLC0415
    from edge_runtime.planner.goals import Goal  # noqa: PLC0415

    if args.yaw is not None and not math.isfinite(args.yaw):
        raise InputError("must be a finite number", field="--yaw")
    if (args.frame == "camera") != (args.camera is not None):
        raise InputError(
            "give --camera for a camera-frame goal, none with --frame site", field="--camera"
        )
    where = {"camera": args.camera} if args.frame == "camera" else {"frame": "site"}
    message: dict[str, Any] = {**where, "waypoints": [_point(text) for text in args.waypoints]}
    if args.yaw is not None:
        message["yaw"] = args.yaw
    Goal.from_json(message, source="--waypoints")  # what the gateway would refuse, refused here
    signer = OperatorSigner(load_key_arg(args.key), _robot_arg(args.robot))
    try:
        frame = signer.sign_goal(message)
    except CommandError as exc:  # over the payload cap
        raise InputError(str(exc), field="--camera/--waypoints") from None
    return _put(args, "goal", frame, "goal")


def run_reload(args: argparse.Namespace) -> int:
    """Query `nerfoot/gateway/<id>/reload` with a signed reload; print the answer."""
    import zenoh  # noqa: PLC0415

    from drivers.operator import request_reload  # noqa: PLC0415

    gateway = _id_arg(args.gateway, "--gateway")
    key = load_key_arg(args.key)
    try:
        with zenoh.open(zenoh_session_config(args)) as session:
            answer = request_reload(session, key, gateway, args.timeout)
    except zenoh.ZError as exc:
        log.error("zenoh: %s", exc)
        return EXIT_FAILURE
    if answer is None:
        log.error("no answer from gateway %s within %.0f s", gateway, args.timeout)
        return EXIT_FAILURE
    result = answer.get("result")
    if result == "ok":
        log.info("gateway %s runs bundle %s", gateway, answer["bundle"]["sha256"])
    else:
        why = answer.get("error") or answer.get("reason")
        log.error("gateway %s: reload %s: %s", gateway, result, why)
    if args.json:
        emit_json(answer)
    return 0 if result == "ok" else EXIT_FAILURE


def _robot_arg(robot: str) -> str:
    return _id_arg(robot, "ROBOT")


def _id_arg(value: str, field: str) -> str:
    from drivers.errors import ConfigError  # noqa: PLC0415
    from drivers.transport import check_robot_id  # noqa: PLC0415

    try:
        return check_robot_id(value)
    except ConfigError as exc:
        raise InputError(str(exc), field=field) from None


def _point(text: str) -> list[float]:
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"{text!r} is not X,Y", field="--waypoints") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{text!r} is not finite", field="--waypoints")
    return [x, y]


def _put(args: argparse.Namespace, suffix: str, payload: bytes, kind: str) -> int:
    """Open a session, wait for the gateway's subscriber, put `payload` once."""
    import zenoh  # noqa: PLC0415

    from drivers.operator import PLAIN_ESTOP  # noqa: PLC0415

    key_expr = f"nerfoot/{_robot_arg(args.robot)}/{suffix}"
    config = zenoh_session_config(args)
    try:
        with zenoh.open(config) as session:
            # BLOCK: one put, then the session closes; under DROP a congested queue
            # would lose the operator's e-stop or goal without a word.
            publisher = session.declare_publisher(
                key_expr,
                express=True,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            deadline = time.monotonic() + args.wait
            while not _matching(publisher) and time.monotonic() < deadline:
                time.sleep(0.01)
            matched = _matching(publisher)
            if not matched:
                log.warning("no gateway subscribes to %s; putting it anyway", key_expr)
            publisher.put(payload)
    except zenoh.ZError as exc:
        log.error("zenoh: %s", exc)
        return EXIT_FAILURE
    log.info("put %s (%d bytes) on %s", kind, len(payload), key_expr)
    if args.json:
        emit_json(
            {
                "key_expr": key_expr,
                "kind": kind,
                "signed": payload != PLAIN_ESTOP,
                "bytes": len(payload),
                "matched": matched,
            }
        )
    return 0 if matched else EXIT_FAILURE


def _matching(publisher: Any) -> bool:
    return bool(publisher.matching_status.matching)
