"""Each transport end to end with real parts: zenoh and serial between two processes, CAN on
python-can's virtual bus with every frame checked against the DBC; the watchdog stops the
robot within timeout + 50 ms after the last valid command on each."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools
import pytest

from drivers import Limits, Receiver, Setpoint, generate_key, open_link
from drivers.serial.nullmodem import NullModem
from tests.drivers.conftest import ROBOT, Listener, free_port, wait_for

pytestmark = pytest.mark.gateway

DBC = Path(__file__).parents[2] / "drivers" / "can" / "nerfoot.dbc"
TIMEOUT = 0.3


def drive(link: Any, n: int = 5, v: float = 2.0, w: float = 0.5) -> None:
    """n commands at 50 Hz with a long validity window, so only the timeout stops the robot."""
    for _ in range(n):
        link.send_velocity(v, w, validity_ms=1000)
        time.sleep(0.02)


def check_watchdog(setpoints: list[dict[str, Any]]) -> None:
    commands = [s for s in setpoints if s["reason"] == "command"]
    stops = [s for s in setpoints if s["reason"] == "watchdog"]
    assert commands and stops, setpoints
    gap = stops[0]["t"] - commands[-1]["t"]
    assert TIMEOUT - 0.01 <= gap <= TIMEOUT + 0.05, gap


def process_test(
    listener: Callable[[list[str]], Listener],
    key_file: Path,
    rx_args: list[str],
    transport: str,
    tx_opts: dict[str, Any],
) -> None:
    proc = listener(
        [
            "--transport",
            transport,
            "--robot",
            ROBOT,
            "--key",
            str(key_file),
            "--v-max",
            "0.5",
            "--timeout",
            str(TIMEOUT),
            *rx_args,
        ]
    )
    from drivers import load_key

    key = load_key(key_file)
    with open_link(transport, ROBOT, key, Limits(v_max=1.0, w_max=1.5), tx_opts) as link:
        wait_for(lambda: link.status is not None, 20, "the robot's first status")
        drive(link)
        wait_for(lambda: any(s["reason"] == "watchdog" for s in proc.setpoints()), 5, "watchdog")
        # the gateway clamped 2.0 to 1.0, the robot clamps again to its own 0.5
        assert {s["v"] for s in proc.setpoints() if s["reason"] == "command"} == {0.5}
        check_watchdog(proc.setpoints())
        assert link.connected
        status = wait_for(lambda: link.status if link.status.state.name == "STOPPED" else None)
        assert status.v == 0.0
    with open_link(transport, ROBOT, generate_key(), options=tx_opts) as intruder:
        if transport == "zenoh":
            wait_for(lambda: intruder.connected, 10, "zenoh")
        intruder.send_velocity(0.3, 0.0)
        wait_for(lambda: "bad_tag" in proc.rejections(), 5, "the rejection line")
    err = proc.stop()
    line = next(x for x in proc.lines if "rejected" in x)
    assert set(line) == {"t", "rejected"}
    assert set(proc.setpoints()[0]) >= {"t", "v", "w", "reason"}, err


@pytest.mark.slow
def test_zenoh_between_processes(listener: Callable[[list[str]], Listener], key_file: Path) -> None:
    port = free_port()
    process_test(
        listener,
        key_file,
        ["--listen", f"tcp/127.0.0.1:{port}"],
        "zenoh",
        {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []},
    )


@pytest.mark.slow
def test_serial_between_processes(
    listener: Callable[[list[str]], Listener], key_file: Path, tmp_path: Path
) -> None:
    with NullModem(tmp_path / "tty") as modem:
        process_test(listener, key_file, ["--port", str(modem.a)], "serial", {"port": str(modem.b)})


@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
def test_can_frames_match_the_dbc(key: bytes, fd: bool) -> None:
    channel = f"dbc-{fd}"
    db = cantools.database.load_file(str(DBC))
    sniffer = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    setpoints: list[Setpoint] = []
    rx = Receiver(
        transport="can",
        robot_id=ROBOT,
        key=key,
        options={"channel": channel},
        timeout_s=TIMEOUT,
        output=setpoints.append,
    )
    try:
        with rx, open_link("can", ROBOT, key, options={"channel": channel, "fd": fd}) as link:
            sent = link.send_velocity(0.25, -0.5, validity_ms=1000)
            drive(link, n=4, v=0.25, w=-0.5)
            wait_for(lambda: any(s.reason == "watchdog" for s in setpoints), 5, "watchdog")
            frames = []
            while (msg := sniffer.recv(timeout=0)) is not None:
                frames.append(msg)
    finally:
        sniffer.shutdown()
    check_watchdog([{"t": s.t, "reason": s.reason} for s in setpoints])
    commands = [f for f in frames if f.arbitration_id in (0x120, 0x140)]
    assert len(commands) == 6  # the link's claim, then five velocity commands
    for msg in frames:
        spec = db.get_message_by_frame_id(msg.arbitration_id)
        assert len(msg.data) == spec.length and bool(msg.is_fd) == spec.is_fd
        fields = spec.decode(msg.data)
        if spec.name in ("NERFOOT_CMD", "NERFOOT_CMD_FD") and fields["Kind"] != "CLAIM":
            assert fields["Kind"] == "VELOCITY"
            assert fields["V"] == pytest.approx(0.25) and fields["W"] == pytest.approx(-0.5)
            assert fields["ValidityMs"] == 1000
        if spec.name == "NERFOOT_CMD_FD":
            assert fields["Session"] == sent.session
    if fd:
        first = db.decode_message(commands[1].arbitration_id, commands[1].data)
        assert first["Seq"] == sent.seq
    else:
        cmd = [f for f in frames if f.arbitration_id in (0x120, 0x121, 0x122)]
        names = [db.get_message_by_frame_id(f.arbitration_id).name for f in cmd]
        # the claim and the first velocity command after it, each with a SYNC
        assert names[:6] == ["NERFOOT_CMD_SYNC", "NERFOOT_CMD", "NERFOOT_CMD_AUTH"] * 2
        sync = db.decode_message(0x122, cmd[3].data)
        assert sync["SeqHigh"] == sent.seq >> 32 and sync["Session"] == sent.session
