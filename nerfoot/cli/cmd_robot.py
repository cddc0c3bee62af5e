"""`nerfoot robot listen|send|state` and `keygen`: the robot side of drive-by-wire.

`listen` is the robot-side receiver (for robots and their simulators); `send` is a bring-up
sender (velocity, or one e-stop or reset); `state` shows or repairs the receiver's state
file; `keygen` makes a per-robot or operator key file. Transport options are shared by both
ends and by `nerfoot bench transport`.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nerfoot.cli.robot_outputs import Printer, add_output_options, build_output
from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.cli.zenoh_args import add_zenoh_group, zenoh_options
from nerfoot.errors import InputError

if TYPE_CHECKING:
    import drivers

log = logging.getLogger(__name__)

EXIT_FAILURE = 1


def add_transport_options(parser: argparse.ArgumentParser) -> None:
    """The options that pick and configure a transport, shared by listen, send and bench."""
    parser.add_argument("--transport", choices=("zenoh", "serial", "can"), required=True)
    parser.add_argument("--robot", required=True, help="robot id (key expressions use it)")
    parser.add_argument("--key", required=True, type=Path, help="the robot's key file (mode 600)")
    parser.add_argument("--v-max", type=float, default=1.0, help="clamp |v| to this (m/s)")
    parser.add_argument("--w-max", type=float, default=1.5, help="clamp |w| to this (rad/s)")
    add_zenoh_group(parser)
    ser = parser.add_argument_group("serial")
    ser.add_argument("--port", help="serial device or pyserial URL")
    ser.add_argument("--baudrate", type=int, default=115200)
    bus = parser.add_argument_group("can")
    bus.add_argument("--interface", default="virtual", help="python-can interface")
    bus.add_argument("--channel", default="nerfoot", help="CAN channel, e.g. can0")
    bus.add_argument("--bitrate", type=int, help="CAN bit rate, where the interface sets it")
    bus.add_argument(
        "--fd",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="send CAN FD frames (default: when the bus supports FD)",
    )


def transport_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `options` mapping for the chosen transport, from the parsed command line."""
    if args.transport == "zenoh":
        return zenoh_options(args)
    if args.transport == "serial":
        if not args.port:
            raise InputError("--port is required with --transport serial", field="--port")
        return {"port": args.port, "baudrate": args.baudrate}
    opts: dict[str, Any] = {"interface": args.interface, "channel": args.channel, "fd": args.fd}
    if args.bitrate is not None:
        opts["bitrate"] = args.bitrate
    return opts


def load_key_arg(path: Path) -> bytes:
    """The key from `--key`, with a key-file problem turned into bad input."""
    import drivers  # noqa: PLC0415 (import-light registration)

    try:
        return drivers.load_key(path)
    except drivers.KeyFileError as exc:
        raise InputError(str(exc)) from None


def limits_arg(args: argparse.Namespace) -> drivers.Limits:
    """Limits from --v-max/--w-max."""
    import drivers  # noqa: PLC0415 (import-light registration)

    try:
        return drivers.Limits(v_max=args.v_max, w_max=args.w_max)
    except drivers.CommandError as exc:
        raise InputError(str(exc), field="--v-max/--w-max") from None


def register(tree: CommandTree) -> None:
    """Add `robot listen`, `robot send` and `keygen`."""
    listen = tree.command(
        "listen",
        run_listen,
        group="robot",
        help="robot-side receiver: verify commands, enforce the watchdog, drive outputs",
    )
    add_transport_options(listen)
    listen.add_argument("--timeout", type=float, default=0.3, help="watchdog timeout (s)")
    listen.add_argument(
        "--lease-ms",
        type=int,
        default=1000,
        help="a gateway that sent no valid frame this long loses the lease (docs/protocol.md)",
    )
    listen.add_argument("--duration", type=float, help="exit after this many seconds")
    listen.add_argument(
        "--max-clock-skew",
        type=float,
        default=None,
        help="with NTP-synced clocks: refuse commands whose counter is this far (s) from now",
    )
    listen.add_argument("--json", action="store_true", help="one JSON line per setpoint/rejection")
    add_output_options(listen)
    add_state_option(listen)

    send = tree.command(
        "send",
        run_send,
        group="robot",
        help="bring-up sender: signed velocity commands, or one e-stop or reset",
    )
    add_transport_options(send)
    once = send.add_mutually_exclusive_group()
    once.add_argument("--estop", action="store_true", help="send one signed emergency stop")
    once.add_argument(
        "--reset", action="store_true", help="send one signed reset (releases an e-stop)"
    )
    send.add_argument("--v", type=float, default=0.0, help="linear velocity (m/s)")
    send.add_argument("--w", type=float, default=0.0, help="angular velocity (rad/s)")
    send.add_argument("--rate", type=float, default=20.0, help="commands per second")
    send.add_argument("--duration", type=float, default=2.0, help="seconds to send for")
    send.add_argument("--validity-ms", type=int, default=200, help="validity window per command")
    send.add_argument("--wait", type=float, default=2.0, help="wait up to this for the robot (s)")
    send.add_argument("--json", action="store_true", help="print a summary as JSON")

    state = tree.command(
        "state",
        run_state,
        group="robot",
        help="show the receiver's state file, or forget its counter (lock-out recovery)",
    )
    state.add_argument("--robot", required=True, help="robot id")
    add_state_option(state)
    state.add_argument(
        "--forget-counter",
        action="store_true",
        help="clear the stored replay counter (keeps the e-stop latch); stop the receiver first",
    )
    state.add_argument("--json", action="store_true", help="print the state as JSON")

    keygen = tree.command("keygen", run_keygen, help="write a new key file (mode 600)")
    keygen.add_argument("--out", type=Path, required=True, help="key file to create")
    keygen.add_argument("--force", action="store_true", help="overwrite an existing file")
    keygen.add_argument(
        "--operator",
        action="store_true",
        help="an operator key (signs goals and e-stop releases), not a robot's key",
    )


def add_state_option(parser: argparse.ArgumentParser) -> None:
    """`--state FILE`: the receiver's state file (replay counter, e-stop latch)."""
    parser.add_argument(
        "--state",
        type=Path,
        help="receiver state file (default: receiver-<robot>.json in $NERFOOT_STATE_DIR, "
        "$STATE_DIRECTORY or the XDG state folder)",
    )


def state_path_arg(args: argparse.Namespace) -> Path:
    """The state file from --state, or the robot's default one."""
    from drivers.receiver_state import default_state_path  # noqa: PLC0415 (import-light)

    path: Path = args.state if args.state is not None else default_state_path(args.robot)
    return path


def _failure(exc: Exception) -> int:
    """A transport that cannot be opened is not bad input: one line, exit status 1."""
    print(f"nerfoot: error: {exc}", file=sys.stderr)
    return EXIT_FAILURE


def _stop_on_sigterm() -> threading.Event:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    return stop


def run_listen(args: argparse.Namespace) -> int:
    """Run the receiver until interrupted (or --duration), driving the --output outputs."""
    import drivers  # noqa: PLC0415 (import-light registration)

    key = load_key_arg(args.key)
    printer = Printer(args.json)

    def on_reject(r: drivers.Rejected) -> None:
        printer.put({"t": round(r.t, 6), "rejected": r.reason})

    try:
        output = build_output(args, printer)
        receiver = drivers.Receiver(
            transport=args.transport,
            robot_id=args.robot,
            key=key,
            options=transport_options(args),
            limits=limits_arg(args),
            timeout_s=args.timeout,
            lease_s=args.lease_ms / 1000.0,
            max_clock_skew_s=args.max_clock_skew,
            output=output,
            on_reject=on_reject,
            state_path=state_path_arg(args),
        )
    except drivers.ConfigError as exc:
        printer.close()
        raise InputError(str(exc)) from None
    except drivers.TransportError as exc:
        printer.close()
        return _failure(exc)
    stop = _stop_on_sigterm()
    try:
        output.open()  # before the receiver starts: every setpoint it applies goes out
        receiver.start()
        log.info("listening for %s on %s", args.robot, args.transport)
        stop.wait(args.duration)
    except drivers.ConfigError as exc:  # a zenoh config file zenoh refuses, found on open
        raise InputError(" ".join(str(exc).split())) from None  # zenoh's message spans lines
    except drivers.TransportError as exc:
        return _failure(exc)
    except KeyboardInterrupt:
        log.info("interrupted")
    finally:
        receiver.close()  # applies its final stop through the outputs, so they close after
        output.close()
        printer.close()
    log.info("receiver stats: %s", receiver.stats)
    return 0


def run_send(args: argparse.Namespace) -> int:
    """Send velocity commands at --rate for --duration, then a stop; or one e-stop or reset."""
    import drivers  # noqa: PLC0415 (import-light registration)

    key = load_key_arg(args.key)
    if args.rate <= 0 or args.duration < 0:
        raise InputError("--rate must be > 0 and --duration >= 0", field="--rate")
    limits = limits_arg(args)
    if not 1 <= args.validity_ms <= limits.validity_ms_max:
        raise InputError(f"must be in 1..{limits.validity_ms_max}", field="--validity-ms")
    try:
        limits.clamp(args.v, args.w)
    except drivers.CommandError as exc:
        raise InputError(str(exc), field="--v/--w") from None
    try:
        link = drivers.open_link(args.transport, args.robot, key, limits, transport_options(args))
    except drivers.ConfigError as exc:
        raise InputError(str(exc)) from None
    except drivers.TransportError as exc:
        return _failure(exc)
    stop = _stop_on_sigterm()
    with link:
        _wait_for_status(link, args.wait, stop)
        if args.estop or args.reset:
            return _send_once(link, args, stop)
        sent, failed, stopped = _drive(link, args, stop)
        status = link.status
    if args.json:
        emit_json(
            {
                "sent": sent,
                "failed": failed,
                "stopped": stopped,
                "clamped": link.stats.clamped,
                "status": _status_json(status),
            }
        )
    return 0 if failed == 0 and stopped else EXIT_FAILURE


def _wait_for_status(link: drivers.CommandLink, wait_s: float, stop: threading.Event) -> None:
    """Wait up to `wait_s` for the robot's first status (sending anyway without one)."""
    deadline = time.monotonic() + wait_s
    while link.status is None and time.monotonic() < deadline and not stop.is_set():
        time.sleep(0.01)
    if link.status is None:
        log.warning("no status from %s yet; sending anyway", link.robot_id)


def _drive(
    link: drivers.CommandLink, args: argparse.Namespace, stop: threading.Event
) -> tuple[int, int, bool]:
    """Velocity commands at --rate for --duration, then the final stop: (sent, failed, stopped)."""
    import drivers  # noqa: PLC0415 (import-light registration)

    sent = failed = 0
    period = 1.0 / args.rate
    start = time.monotonic()
    try:
        while not stop.is_set() and time.monotonic() - start < args.duration:
            try:
                link.send_velocity(args.v, args.w, validity_ms=args.validity_ms)
                sent += 1
            except drivers.TransportError as exc:
                failed += 1
                log.warning("send failed: %s", exc)
            stop.wait(max(0.0, start + (sent + failed) * period - time.monotonic()))
    except KeyboardInterrupt:
        log.info("interrupted")
    finally:
        stopped = _send_stop(link)
    return sent, failed, stopped


def _send_once(link: drivers.CommandLink, args: argparse.Namespace, stop: threading.Event) -> int:
    """One signed e-stop or reset; then wait up to --wait for a status that shows it."""
    import drivers  # noqa: PLC0415 (import-light registration)

    kind = "estop" if args.estop else "reset"
    try:
        command = (link.send_estop if args.estop else link.send_reset)(args.validity_ms)
    except drivers.TransportError as exc:
        return _failure(exc)
    deadline = time.monotonic() + args.wait
    while time.monotonic() < deadline and not stop.is_set():
        status = link.status
        if status is not None and status.last_seq >= command.seq:
            break
        time.sleep(0.01)
    status = link.status
    acknowledged = status is not None and status.last_seq >= command.seq
    if not acknowledged:
        log.warning("%s sent, but %s has not acknowledged it", kind, link.robot_id)
    if args.json:
        emit_json({"sent": kind, "acknowledged": acknowledged, "status": _status_json(status)})
    return 0 if acknowledged else EXIT_FAILURE


def _status_json(status: drivers.RobotStatus | None) -> dict[str, Any] | None:
    """The parts of a status reply `robot send --json` prints."""
    if status is None:
        return None
    return {
        "state": status.state.name.lower(),
        "v": status.v,
        "w": status.w,
        "rejected": status.rejected,
    }


def _send_stop(link: drivers.CommandLink) -> bool:
    """Send the final stop; False (and an error logged) when it could not go out."""
    import drivers  # noqa: PLC0415 (import-light registration)

    try:
        link.send_stop()
    except drivers.TransportError as exc:
        log.error("final stop not sent (the robot's watchdog will stop it): %s", exc)
        return False
    return True


def run_state(args: argparse.Namespace) -> int:
    """Print the receiver's state; with --forget-counter clear its counter, keep its latch."""
    import drivers  # noqa: PLC0415 (import-light registration)
    from drivers.receiver_state import (  # noqa: PLC0415 (import-light registration)
        ReceiverState,
        load_receiver_state,
        save_receiver_state,
    )
    from drivers.transport import check_robot_id  # noqa: PLC0415 (import-light registration)

    try:
        check_robot_id(args.robot)
    except drivers.ConfigError as exc:
        raise InputError(str(exc)) from None
    path = state_path_arg(args)
    try:
        state = load_receiver_state(path, args.robot)
        if args.forget_counter:
            state = ReceiverState(None, state.estopped)
            save_receiver_state(path, args.robot, state)
            log.warning(
                "%s: counter forgotten; until the next command is accepted a recorded command "
                "would be taken as new (use --max-clock-skew where clocks are synced)",
                path,
            )
    except drivers.ConfigError as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError(f"cannot write state file: {exc.strerror}", path=path) from None
    record = {"state": str(path), "last_seq": state.last_seq, "estopped": state.estopped}
    if args.json:
        emit_json(record)
    else:
        print(" ".join(f"{k}={v}" for k, v in record.items()))
    return 0


def run_keygen(args: argparse.Namespace) -> int:
    """Write a fresh random key to --out with mode 600."""
    import drivers  # noqa: PLC0415 (import-light registration)

    try:
        drivers.write_key(args.out, drivers.generate_key(), overwrite=args.force)
    except drivers.KeyFileError as exc:
        raise InputError(str(exc)) from None
    if args.operator:
        hint = "an operator key: copy it to operator machines and the gateway, never to a robot"
    else:
        hint = "copy it to the robot and the gateway"
    print(f"wrote {args.out} (32-byte key, mode 600): {hint}")
    return 0
