"""`nerfoot robot listen --output NAME`: the outputs the robot-side receiver drives, by name.

`OUTPUTS` maps each name to a factory building that output from the command line, and the
choices of `--output` come from it: `print` prints each setpoint (a line, or JSON with
`--json`); `ros2` publishes it as a ROS 2 Twist over zenoh (drivers/ros2/; docs/drivers.md,
"ROS 2 robots"). Factories import the drivers lazily, so registering the command stays light.
"""

from __future__ import annotations

import argparse
import queue
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from nerfoot.cli.tree import emit_json
from nerfoot.cli.zenoh_args import zenoh_options
from nerfoot.errors import InputError

if TYPE_CHECKING:
    from drivers import ActuatorOutput, Setpoint
    from drivers.outputs import FanOut

DEFAULT_OUTPUT = "print"


class Printer:
    """Prints events from the receiver's thread on a thread of its own, so a slow stdout
    never delays the watchdog."""

    def __init__(self, as_json: bool) -> None:
        self._json = as_json
        self._queue: queue.SimpleQueue[dict[str, Any] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def put(self, event: dict[str, Any]) -> None:
        """Queue `event` for printing."""
        self._queue.put(event)

    def close(self) -> None:
        """Print what is queued, then stop."""
        self._queue.put(None)
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while (event := self._queue.get()) is not None:
            if self._json:
                emit_json(event)
            else:
                print(" ".join(f"{k}={v}" for k, v in event.items()), flush=True)


OutputFactory = Callable[[argparse.Namespace, Printer], "ActuatorOutput"]


def _setpoint_event(sp: Setpoint) -> dict[str, Any]:
    return {
        "t": round(sp.t, 6),
        "v": round(sp.v, 6),
        "w": round(sp.w, 6),
        "reason": sp.reason,
        "seq": sp.seq,
        "session": f"{sp.session:08x}",
    }


def print_output(args: argparse.Namespace, printer: Printer) -> ActuatorOutput:
    """Each setpoint printed: `t v w reason seq session`, or one JSON line with --json (the
    session, in hex, names the gateway that commanded it: 00000000 for the robot's own)."""
    from drivers.receiver import CallbackOutput  # noqa: PLC0415 (import-light registration)

    return CallbackOutput(lambda sp: printer.put(_setpoint_event(sp)))


def ros2_output(args: argparse.Namespace, printer: Printer) -> ActuatorOutput:
    """Each setpoint as a ROS 2 Twist over zenoh, on a session of its own. The zenoh group
    configures it (with --transport zenoh, the receiver's network, minus --listen: the
    receiver's session holds those ports), plus the --ros2-connect endpoints."""
    from drivers.ros2.output import Ros2Output  # noqa: PLC0415 (import-light registration)
    from drivers.zenoh.transport import LOOPBACK  # noqa: PLC0415 (import-light registration)

    session = zenoh_options(args)
    session["connect"] += args.ros2_connect
    if args.transport == "zenoh" and args.mode == "peer":
        session["listen"] = [LOOPBACK]
    reachable = session["connect"] or session.get("listen") not in (None, [LOOPBACK])
    if not (reachable or args.multicast_scouting or args.zenoh_config):
        # a session on a random loopback port that connects nowhere is found by nobody
        raise InputError(
            "--output ros2 reaches no bridge: give its endpoint (e.g. tcp/127.0.0.1:7447), "
            "or --connect, --multicast-scouting or --zenoh-config",
            field="--ros2-connect",
        )
    return Ros2Output(
        {
            "topic": args.ros2_topic,
            "namespace": args.ros2_namespace,
            "keys": args.ros2_keys,
            "domain": args.ros2_domain,
            "zenoh": session,
        }
    )


OUTPUTS: dict[str, OutputFactory] = {"print": print_output, "ros2": ros2_output}


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """`--output NAME` (repeatable) and the options of the outputs that take any."""
    parser.add_argument(
        "--output",
        action="append",
        choices=sorted(OUTPUTS),
        help=f"where setpoints go, repeatable (default {DEFAULT_OUTPUT})",
    )
    ros2 = parser.add_argument_group("ros2 output (docs/drivers.md, 'ROS 2 robots')")
    ros2.add_argument("--ros2-topic", default="cmd_vel", help="ROS 2 topic of the base driver")
    ros2.add_argument(
        "--ros2-namespace", default="", help="namespace before the topic (the bridge's namespace)"
    )
    ros2.add_argument(
        "--ros2-keys",
        choices=("bridge", "rmw_zenoh"),
        default="bridge",
        help="zenoh key format: zenoh-bridge-ros2dds (default) or rmw_zenoh (Jazzy and later)",
    )
    ros2.add_argument(
        "--ros2-domain", type=int, default=0, help="ROS_DOMAIN_ID (rmw_zenoh keys only)"
    )
    ros2.add_argument(
        "--ros2-connect",
        action="append",
        default=[],
        help="endpoint of the bridge or rmw_zenoh router, repeatable (e.g. tcp/127.0.0.1:7447)",
    )


def build_output(args: argparse.Namespace, printer: Printer) -> FanOut:
    """The outputs --output names (each once, in order), validated, not yet opened."""
    from drivers.outputs import FanOut  # noqa: PLC0415 (import-light registration)

    names = dict.fromkeys(args.output or [DEFAULT_OUTPUT])
    return FanOut([OUTPUTS[name](args, printer) for name in names])
