"""The gateway link and the receiver's behaviour: restarts, emergency stop, validity windows,
clamping, port loss, bad options."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from drivers import (
    CommandError,
    ConfigError,
    Limits,
    Receiver,
    Setpoint,
    TransportError,
    open_link,
)
from drivers.serial.nullmodem import NullModem
from tests.drivers.conftest import ROBOT, free_port, wait_for

pytestmark = pytest.mark.gateway

_n = iter(range(10**6))


@contextmanager
def pair(
    transport: str, key: bytes, tmp_path: Path, **rx: Any
) -> Iterator[tuple[Receiver, list[Setpoint], dict[str, Any], NullModem | None]]:
    """A running receiver, what it applied, and the gateway options that reach it."""
    modem = None
    if transport == "zenoh":
        port = free_port()
        rx_opts: dict[str, Any] = {"listen": [f"tcp/127.0.0.1:{port}"]}
        tx_opts: dict[str, Any] = {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}
    elif transport == "serial":
        modem = NullModem(tmp_path / f"tty{next(_n)}")
        rx_opts, tx_opts = {"port": str(modem.a)}, {"port": str(modem.b)}
    else:
        rx_opts = tx_opts = {"channel": f"link{next(_n)}"}
    applied: list[Setpoint] = []
    receiver = Receiver(
        transport=transport, robot_id=ROBOT, key=key, options=rx_opts, output=applied.append, **rx
    )
    try:
        with receiver:
            yield receiver, applied, tx_opts, modem
    finally:
        if modem is not None:
            modem.unplug()


def applied_v(applied: list[Setpoint], n: int) -> float:
    wait_for(lambda: len(applied) >= n, 10, f"{n} setpoints")
    return applied[n - 1].v


@pytest.mark.parametrize("transport", ["zenoh", "serial", "can"])
def test_restarted_gateway_is_not_locked_out(transport: str, key: bytes, tmp_path: Path) -> None:
    with pair(transport, key, tmp_path) as (rx, applied, opts, _):
        for n, v in enumerate((0.1, 0.2, 0.3), start=1):
            with open_link(transport, ROBOT, key, options=opts) as link:
                if transport == "zenoh":
                    wait_for(lambda link=link: link.connected, 10, "zenoh")
                link.send_velocity(v, 0.0)
                assert applied_v(applied, 2 * n - 1) == pytest.approx(v, abs=1e-3)
            wait_for(lambda n=n: len(applied) >= 2 * n, 5, "the watchdog stop")
        assert not rx.stats.rejected.get("replay")


@pytest.mark.parametrize("transport", ["zenoh", "serial", "can", "can-fd"])
def test_only_a_reset_releases_an_estop_and_it_moves_nothing(
    transport: str, key: bytes, tmp_path: Path
) -> None:
    """ISO 13850 on the robot: a stop leaves an e-stop latched (velocity is ignored and
    counted, the status says ESTOPPED); a signed reset releases it and applies no motion."""
    name = transport.removesuffix("-fd")
    with pair(name, key, tmp_path) as (rx, applied, opts, _):
        tx_opts = opts | ({"fd": True} if transport == "can-fd" else {})
        with open_link(name, ROBOT, key, options=tx_opts) as link:
            if name == "zenoh":
                wait_for(lambda: link.connected, 10, "zenoh")

            def state() -> str | None:
                return None if link.status is None else link.status.state.name

            link.send_velocity(0.4, 0.0, validity_ms=1000)
            wait_for(lambda: len(applied) >= 1, 10, "the first command")
            link.send_estop()
            link.send_stop()
            link.send_velocity(0.5, 0.0)
            wait_for(lambda: rx.stats.ignored_estopped == 1, 5, "the ignored command")
            wait_for(lambda: state() == "ESTOPPED", 5, "a status saying ESTOPPED")
            assert rx.estopped
            link.send_reset()
            wait_for(lambda: len(applied) >= 4, 5, "the reset")
            wait_for(lambda: state() == "STOPPED", 5, "a status saying STOPPED")
            assert not rx.estopped and (applied[3].v, applied[3].w) == (0.0, 0.0)
            link.send_velocity(0.6, 0.0)
            wait_for(lambda: len(applied) >= 5, 5, "a command after the reset")
    assert [s.reason for s in applied[:5]] == ["command", "estop", "stop", "reset", "command"]
    assert applied[4].v == pytest.approx(0.6, abs=1e-3)


def test_validity_window_stops_before_timeout(key: bytes, tmp_path: Path) -> None:
    with (
        pair("can", key, tmp_path, timeout_s=1.0) as (_, applied, opts, _m),
        open_link("can", ROBOT, key, options=opts) as link,
    ):
        link.send_velocity(0.3, 0.0, validity_ms=100)
        wait_for(lambda: len(applied) >= 2, 5, "the stop")
        assert applied[1].reason == "watchdog"
        assert 0.09 <= applied[1].t - applied[0].t <= 0.15


def test_heartbeat_does_not_extend_motion(key: bytes, tmp_path: Path) -> None:
    with (
        pair("can", key, tmp_path) as (rx, applied, opts, _),
        open_link("can", ROBOT, key, options=opts) as link,
    ):
        link.send_velocity(0.3, 0.0, validity_ms=1000)
        for _ in range(8):
            link.send_heartbeat()
            time.sleep(0.05)
        wait_for(lambda: len(applied) >= 2, 5, "the stop")
        assert applied[1].reason == "watchdog"
        assert applied[1].t - applied[0].t <= 0.35
        assert rx.stats.accepted == 10  # the claim before the velocity, the velocity, 8 beats


def test_receiver_clamps_to_its_own_limits(key: bytes, tmp_path: Path) -> None:
    with (
        pair("can", key, tmp_path, limits=Limits(v_max=0.2, w_max=0.1)) as (_, applied, opts, _m),
        open_link("can", ROBOT, key, Limits(v_max=1.0, w_max=1.0), opts) as link,
    ):
        sent = link.send_velocity(5.0, -5.0)
        assert (sent.v, sent.w) == (1.0, -1.0)
        assert link.stats.clamped == 1
        wait_for(lambda: applied)
        assert applied[0].v == pytest.approx(0.2) and applied[0].w == pytest.approx(-0.1)


def test_serial_port_that_disappears_is_reopened(key: bytes, tmp_path: Path) -> None:
    with (
        pair("serial", key, tmp_path) as (rx, applied, opts, modem),
        open_link("serial", ROBOT, key, options=opts) as link,
    ):
        assert modem is not None
        link.send_velocity(0.1, 0.0)
        wait_for(lambda: applied)
        modem.unplug()
        wait_for(lambda: not rx.connected, 5, "the receiver to notice")
        with pytest.raises(TransportError):
            for _ in range(50):
                link.send_velocity(0.1, 0.0)
                time.sleep(0.01)
        assert not link.connected
        modem.plug()
        wait_for(lambda: rx.connected and link.connected, 5, "both ends to reopen")
        link.send_velocity(0.2, 0.0)
        wait_for(lambda: any(abs(s.v - 0.2) < 1e-3 for s in applied), 5, "a command after reopen")


def test_bad_commands_and_options_raise(key: bytes) -> None:
    with pytest.raises(ConfigError, match="unknown transport"):
        open_link("carrier-pigeon", ROBOT, key)
    with pytest.raises(ConfigError, match="robot_id"):
        open_link("can", "no/slashes", key)
    with pytest.raises(ConfigError, match="key"):
        open_link("can", ROBOT, b"short")
    with pytest.raises(ConfigError, match="zenoh options: mode"):
        open_link("zenoh", ROBOT, key, options={"mode": "router!"})
    with pytest.raises(ConfigError, match="serial options: port"):
        open_link("serial", ROBOT, key, options={})
    with pytest.raises(TransportError):
        open_link("serial", ROBOT, key, options={"port": "/nonexistent/tty"})
    with open_link("can", ROBOT, key, options={"channel": "bad-commands"}) as link:
        with pytest.raises(CommandError):
            link.send_velocity(math.nan, 0.0)
        with pytest.raises(CommandError):
            link.send_velocity(0.1, 0.0, validity_ms=0)
        assert link.stats.sent == 0
    link.close()
    with pytest.raises(TransportError):
        link.send_stop()
    for bad in ({"timeout_s": 0.0}, {"status_period_s": 0.0}, {"max_clock_skew_s": -1.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            Receiver("can", ROBOT, key, options={"channel": "bad-options"}, **bad)  # type: ignore[arg-type]
    receiver = Receiver("serial", ROBOT, key, options={"port": "/nonexistent/tty"})
    with pytest.raises(TransportError):
        receiver.start()
    receiver.close()  # after a failed start: closes the transport, joins no thread


def test_clock_skew_bound_refuses_old_recordings(key: bytes, tmp_path: Path) -> None:
    """After a robot restart, a recording older than the skew bound is not a new session."""
    from drivers import Command, Kind
    from drivers.can.codec import CanCodec
    from drivers.can.transport import CanTransport
    from drivers.transport import Role

    with pair("can", key, tmp_path, max_clock_skew_s=2.0) as (rx, applied, opts, _):
        raw = CanTransport(ROBOT, Role.GATEWAY, opts)
        raw.open(lambda unit: None)
        try:
            codec = CanCodec(key, ROBOT, "NERFOOT_CMD", "NERFOOT_STATUS", fd=False)
            old_seq = (int(time.time()) - 60) * 10**6
            recorded = Command(Kind.VELOCITY, 0.5, 0.0, old_seq, time.monotonic(), 200, 7)
            raw.write(codec.encode(recorded))
            wait_for(lambda: rx.stats.rejected["stale"] == 1, 5, "the stale rejection")
        finally:
            raw.close()
        with open_link("can", ROBOT, key, options=opts) as link:
            link.send_velocity(0.1, 0.0)
            wait_for(lambda: applied, 5, "a live command")


def test_receiver_survives_a_failing_decoder(key: bytes, tmp_path: Path) -> None:
    """Even a bug in decoding must not silence the watchdog."""
    with (
        pair("can", key, tmp_path) as (rx, applied, opts, _),
        open_link("can", ROBOT, key, options=opts) as link,
    ):
        link.send_velocity(0.3, 0.0, validity_ms=1000)
        wait_for(lambda: applied)
        rx._codec.decode = None  # type: ignore[assignment,method-assign]
        link.send_velocity(0.3, 0.0, validity_ms=1000)
        wait_for(lambda: len(applied) >= 2, 5, "the stop")
        assert applied[1].reason == "watchdog" and applied[1].t - applied[0].t < 0.1
        assert rx.stats.rejected["internal"] >= 1


@pytest.mark.slow
def test_zenoh_gateway_reconnects_to_a_restarted_robot(key: bytes) -> None:
    port = free_port()
    rx_opts = {"listen": [f"tcp/127.0.0.1:{port}"]}
    with open_link("zenoh", ROBOT, key, options={"connect": [f"tcp/127.0.0.1:{port}"]}) as link:
        assert not link.connected  # the robot is not up yet: the gateway still starts
        for v in (0.1, 0.2):
            applied: list[Setpoint] = []
            with Receiver(
                transport="zenoh", robot_id=ROBOT, key=key, options=rx_opts, output=applied.append
            ) as rx:
                wait_for(lambda: link.connected, 15, "zenoh to (re)connect")
                wait_for(lambda rx=rx: rx.connected, 5, "the robot to see the gateway's token")

                def driven(applied: list[Setpoint] = applied, v: float = v) -> bool:
                    # sent at the camera rate, as a gateway does: a first command may go out
                    # while the link still believes the restarted robot's lease its own (the
                    # old robot's status is under HELD_STATUS_S old); the next one claims
                    if not applied:
                        link.send_velocity(v, 0.0)
                        time.sleep(0.1)
                    return bool(applied)

                wait_for(driven, 5, "the command")
                assert applied[0].v == pytest.approx(v)
            wait_for(lambda: not link.connected, 5, "the gateway to notice")
        with Receiver(transport="zenoh", robot_id=ROBOT, key=key, options=rx_opts) as rx:
            wait_for(lambda: rx.connected, 15, "the gateway's token")
            link.close()
            wait_for(lambda: not rx.connected, 5, "the token to go away with the gateway")
