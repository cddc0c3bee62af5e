"""`nerfoot bench transport --json`: drive-by-wire latency (send to apply) and throughput.

zenoh over loopback TCP and serial over a pseudo-terminal pair each run the receiver as a
separate `nerfoot robot listen` process; CAN runs on python-can's virtual bus, which only
exists inside one process, so its receiver is a thread of this one. Latency is from the
moment the gateway stamps a command to the moment the receiver applies it, both on the
machine's monotonic clock (shared between processes on Linux).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError
from nerfoot.net import free_port

if TYPE_CHECKING:
    import drivers

log = logging.getLogger(__name__)

ROBOT = "bench"
TRANSPORTS = ("zenoh", "serial", "can")
SETUP = {
    "zenoh": "two processes, tcp/127.0.0.1, multicast scouting off",
    "serial": "two processes, pseudo-terminal pair joined by a relay thread",
    "can": "python-can virtual bus, receiver thread in the same process (classic CAN frames)",
}


def register(tree: CommandTree) -> None:
    """Add `bench transport`."""
    parser = tree.command(
        "transport",
        run,
        group="bench",
        help="command latency send->apply (p50/p99) and messages/s per transport",
    )
    parser.add_argument("--count", type=int, default=300, help="commands timed per transport")
    parser.add_argument("--rate", type=float, default=100.0, help="commands/s while timing")
    parser.add_argument("--burst-s", type=float, default=1.0, help="seconds of back-to-back sends")
    parser.add_argument(
        "--transports", default=",".join(TRANSPORTS), help="comma-separated subset to run"
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


class Applied:
    """What the receiver applied: command counter -> receiver time, plus rejections."""

    def __init__(self) -> None:
        self.at: dict[int, float] = {}
        self.rejected = 0
        self.ready = threading.Event()

    def record(self, event: dict[str, Any]) -> None:
        """Take one `robot listen --json` event (a setpoint or a rejection)."""
        if "rejected" in event:
            self.rejected += 1
        elif event.get("reason") == "command":
            self.at[int(event["seq"])] = float(event["t"])


@contextmanager
def listener_process(args: list[str], applied: Applied) -> Iterator[None]:
    """`nerfoot robot listen --json` in a child process, its lines recorded in `applied`."""
    cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "robot", "listen", "--json", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            applied.record(json.loads(line))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        yield
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(timeout=2)


@contextmanager
def receiver_side(
    transport: str, key_file: Path, key: bytes, folder: Path, applied: Applied
) -> Iterator[dict[str, Any]]:
    """Start the robot end; yields the gateway's transport options."""
    import drivers  # noqa: PLC0415 (import-light registration)
    from drivers.serial.nullmodem import NullModem  # noqa: PLC0415

    common = [
        "--transport",
        transport,
        "--robot",
        ROBOT,
        "--key",
        str(key_file),
        "--timeout",
        "1.0",
        "--v-max",
        "10",
        "--w-max",
        "10",
    ]
    if transport == "zenoh":
        port = free_port()
        with listener_process([*common, "--listen", f"tcp/127.0.0.1:{port}"], applied):
            yield {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}
    elif transport == "serial":
        with (
            NullModem(folder / "tty") as modem,
            listener_process([*common, "--port", str(modem.a)], applied),
        ):
            yield {"port": str(modem.b)}
    else:

        def output(sp: drivers.Setpoint) -> None:
            applied.record({"reason": sp.reason, "seq": sp.seq, "t": sp.t})

        def rejected(r: drivers.Rejected) -> None:
            applied.record({"rejected": r.reason})

        opts = {"channel": "nerfoot-bench", "fd": False}
        with drivers.Receiver(
            transport="can",
            robot_id=ROBOT,
            key=key,
            options=opts,
            timeout_s=1.0,
            limits=drivers.Limits(10.0, 10.0),
            output=output,
            on_reject=rejected,
        ):
            yield opts


def wait(predicate: Callable[[], bool], timeout: float) -> bool:
    """Poll until `predicate` or `timeout`."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def bench_one(transport: str, count: int, rate: float, burst_s: float) -> dict[str, Any]:
    """Latency and throughput of one transport."""
    import numpy as np  # noqa: PLC0415

    import drivers  # noqa: PLC0415

    with ExitStack() as stack:
        folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="nerfoot-bench-")))
        key = drivers.generate_key()
        drivers.write_key(folder / "bench.key", key)
        applied = Applied()
        opts = stack.enter_context(
            receiver_side(transport, folder / "bench.key", key, folder, applied)
        )
        link = stack.enter_context(drivers.open_link(transport, ROBOT, key, options=opts))
        if not wait(lambda: link.status is not None, 30):
            raise RuntimeError(f"{transport}: the receiver never answered")
        sent: dict[int, float] = {}
        period, start = 1.0 / rate, time.monotonic()
        for i in range(count):
            cmd = link.send_velocity(0.1, 0.0, validity_ms=500)
            sent[cmd.seq] = cmd.t
            time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
        wait(lambda: all(s in applied.at for s in sent), 2.0)
        latency = np.array([applied.at[s] - t for s, t in sent.items() if s in applied.at]) * 1e3
        burst: dict[int, float] = {}
        t0 = time.monotonic()
        while time.monotonic() - t0 < burst_s:
            cmd = link.send_velocity(0.2, 0.0, validity_ms=1000)
            burst[cmd.seq] = cmd.t
        wait(lambda: all(s in applied.at for s in burst), 3.0)
        done = [applied.at[s] for s in burst if s in applied.at]
        span = (max(done) - t0) if done else float("nan")
        link.send_stop()
    return {
        "setup": SETUP[transport],
        "latency_ms": {
            "p50": round(float(np.percentile(latency, 50)), 3),
            "p99": round(float(np.percentile(latency, 99)), 3),
            "max": round(float(latency.max()), 3),
            "n": len(latency),
            "lost": count - len(latency),
        },
        "msgs_per_s": round(len(done) / span, 1) if done else 0.0,
        "burst_sent": len(burst),
        "burst_applied": len(done),
        "rejected": applied.rejected,
    }


def run(args: argparse.Namespace) -> int:
    """Run the benchmark for each chosen transport."""
    chosen = [t.strip() for t in args.transports.split(",") if t.strip()]
    unknown = sorted(set(chosen) - set(TRANSPORTS))
    if unknown or not chosen:
        raise InputError(
            f"unknown transport(s) {unknown}; choose from {TRANSPORTS}", field="--transports"
        )
    if args.count < 10 or args.rate <= 0 or args.burst_s <= 0:
        raise InputError("need --count >= 10, --rate > 0, --burst-s > 0", field="--count")
    results = {t: bench_one(t, args.count, args.rate, args.burst_s) for t in chosen}
    report = {
        "transports": results,
        "count": args.count,
        "rate_hz": args.rate,
        "cpus": os.cpu_count(),
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }
    if args.json:
        emit_json(report)
    else:
        for name, r in results.items():
            lat = r["latency_ms"]
            print(
                f"{name:7s} p50 {lat['p50']:.3f} ms  p99 {lat['p99']:.3f} ms  "
                f"{r['msgs_per_s']:.0f} msg/s  ({r['setup']})"
            )
    return 0
