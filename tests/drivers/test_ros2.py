"""`--output ros2`: setpoints as ROS 2 Twists on zenoh, decoded by rosbags.

Real zenoh sessions on 127.0.0.1, the real receiver and gateway link; a zenoh session stands
in for zenoh-bridge-ros2dds (or rmw_zenoh's router) and rosbags decodes what it received.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import zenoh
from zenoh.ext import Int64, UInt8, z_deserialize

from drivers import ConfigError, Limits, Receiver, Setpoint, TransportError, open_link
from drivers.outputs import FanOut
from drivers.receiver import CallbackOutput
from drivers.ros2.keys import ros2_name
from drivers.ros2.output import Ros2Output
from drivers.ros2.twist import encode_twist
from drivers.serial.nullmodem import NullModem
from tests.drivers.conftest import ROBOT, Listener, free_port, wait_for
from tests.drivers.ros2_bridge import Bridge, bridge_on

pytestmark = pytest.mark.gateway

# the keys as zenoh-bridge-ros2dds and rmw_zenoh (Jazzy) name ROS 2 `/robot1/cmd_vel`,
# written out here rather than computed by the code under test
BRIDGE_KEY = "robot1/cmd_vel"
RMW_ZENOH_KEY = (
    "0/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
)
ROBOT_LIMITS = Limits(v_max=0.5, w_max=1.0)  # the robot's own: the command is clamped to them
ZERO = (0.0,) * 6


def f32(x: float) -> float:
    """`x` as the wire carries it: velocities are float32 (docs/protocol.md)."""
    value: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return value


@contextmanager
def robot(
    key: bytes, bridge: Bridge, **ros2: Any
) -> Iterator[tuple[Receiver, Ros2Output, list[Setpoint], int]]:
    """A receiver on zenoh driving a ROS 2 output (and a list, to compare) that reaches
    `bridge`; the port a gateway connects to."""
    port = free_port()
    ros2_out = Ros2Output({"namespace": "/robot1", "zenoh": {"connect": [bridge.endpoint]}} | ros2)
    applied: list[Setpoint] = []
    output = FanOut([ros2_out, CallbackOutput(applied.append)])
    receiver = Receiver(
        "zenoh",
        ROBOT,
        key,
        options={"listen": [f"tcp/127.0.0.1:{port}"]},
        limits=ROBOT_LIMITS,
        timeout_s=0.2,
        output=output,
    )
    output.open()
    try:
        with receiver:
            yield receiver, ros2_out, applied, port
    finally:
        output.close()


def drive_until_published(link: Any, bridge: Bridge, v: float, w: float) -> None:
    """Send commands at 20 Hz until the bridge has one (its subscription takes a moment to
    reach the output's session; commands before that are not routed to it)."""
    deadline = time.monotonic() + 10.0
    while not bridge.received():
        assert time.monotonic() < deadline, "no Twist reached the bridge"
        link.send_velocity(v, w, validity_ms=500)
        time.sleep(0.05)


def test_a_verified_command_is_a_twist_and_the_watchdog_stop_a_zero_twist(key: bytes) -> None:
    with (
        bridge_on(BRIDGE_KEY) as bridge,
        robot(key, bridge) as (receiver, ros2_out, applied, port),
        open_link("zenoh", ROBOT, key, options={"connect": [f"tcp/127.0.0.1:{port}"]}) as link,
    ):
        assert ros2_out.key == BRIDGE_KEY
        wait_for(lambda: link.connected and ros2_out.connected, 10, "zenoh and the bridge")
        link.send_velocity(0.8, -0.3)  # v over the robot's limit
        bridge.wait(1, "the Twist")
        first = bridge.received()[0]
        assert first.payload[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation
        assert first.attachment is None
        assert first.twist() == (0.5, 0.0, 0.0, 0.0, 0.0, f32(-0.3))  # v clamped
        wait_for(lambda: receiver.stats.watchdog_stops >= 1, 5, "the watchdog stop")
        samples = bridge.wait(len(applied), "a Twist per setpoint")
    assert [s.twist() for s in samples] == [(sp.v, 0.0, 0.0, 0.0, 0.0, sp.w) for sp in applied]
    assert applied[-1].reason == "watchdog" and samples[-1].twist() == ZERO


def test_rmw_zenoh_keys_carry_the_type_hash_and_an_attachment(key: bytes) -> None:
    with (
        bridge_on(RMW_ZENOH_KEY) as bridge,
        robot(key, bridge, keys="rmw_zenoh") as (_, ros2_out, applied, port),
        open_link("zenoh", ROBOT, key, options={"connect": [f"tcp/127.0.0.1:{port}"]}) as link,
    ):
        wait_for(lambda: link.connected and ros2_out.connected, 10, "zenoh and the router")
        link.send_velocity(0.2, 0.1)
        bridge.wait(1, "the Twist")
        link.send_estop()
        wait_for(lambda: applied[-1].reason == "estop", 5, "the e-stop applied")
        samples = bridge.wait(len(applied), "a Twist per setpoint")
    assert samples[0].twist() == (f32(0.2), 0.0, 0.0, 0.0, 0.0, f32(0.1))
    assert samples[-1].twist() == ZERO  # the e-stop, like every stop
    attachments: list[tuple[int, int, list[int]]] = []
    for sample in samples:
        assert sample.attachment is not None
        # read as rmw_zenoh's AttachmentData reads it: int64 sequence number, int64 timestamp,
        # then std::array<uint8_t, 16> (a length, then that many uint8)
        layout = tuple[Int64, Int64, list[UInt8]]
        attachments.append(z_deserialize(layout, zenoh.ZBytes(sample.attachment)))  # type: ignore[arg-type]
    assert [a[0] for a in attachments] == list(range(1, len(samples) + 1))  # as rmw_zenoh counts
    assert {len(a[2]) for a in attachments} == {16} and len({tuple(a[2]) for a in attachments}) == 1
    assert all(abs(a[1] / 1e9 - time.time()) < 60 for a in attachments)


def test_names_and_bytes() -> None:
    assert ros2_name("", "cmd_vel") == "/cmd_vel"
    assert ros2_name("/robot1/", "/base/cmd_vel") == "/robot1/base/cmd_vel"
    for namespace, topic in (("", ""), ("", "cmd vel"), ("", "2d/cmd_vel"), ("a//b", "x")):
        with pytest.raises(ConfigError, match=r"ros2 (topic|namespace)"):
            ros2_name(namespace, topic)
    with pytest.raises(ConfigError, match="keys"):
        Ros2Output({"keys": "dds"})
    assert len(encode_twist(0.0, 0.0)) == 4 + 6 * 8


def test_an_output_that_fails_keeps_no_setpoint_from_the_others() -> None:
    closed = Ros2Output({})  # never opened
    applied: list[Setpoint] = []
    output = FanOut([closed, CallbackOutput(applied.append)])
    with pytest.raises(TransportError, match="not open"):
        output.apply(Setpoint(0.0, 0.0, 0.0, "stop"))
    assert [sp.reason for sp in applied] == ["stop"]


def test_listen_refuses_a_bad_topic_or_zenoh_config_in_one_line(
    key_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from nerfoot.cli import main

    args = ["robot", "listen", "--transport", "can", "--robot", ROBOT, "--key", str(key_file)]
    args += ["--state", str(tmp_path / "state.json"), "--duration", "0"]
    assert main([*args, "--output", "ros2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--ros2-connect: --output ros2 reaches no bridge" in err
    ros2 = ["--output", "ros2", "--ros2-connect", f"tcp/127.0.0.1:{free_port()}"]
    assert main([*args, *ros2, "--ros2-topic", "cmd vel"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ros2 topic: 'cmd vel'" in err
    bad = tmp_path / "bad.json5"
    bad.write_text("{mode: ")
    assert main([*args, *ros2, "--zenoh-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{bad}: not a valid zenoh config" in err


@pytest.mark.slow
@pytest.mark.process
@pytest.mark.parametrize("transport", ["zenoh", "serial"])
def test_listen_output_ros2_publishes_twists(
    transport: str, key: bytes, key_file: Path, tmp_path: Path, listener: Any
) -> None:
    """The CLI as a process. With zenoh the output joins the receiver's zenoh options (plus
    --ros2-connect); with serial the zenoh group options are the output's own."""
    common = ["--transport", transport, "--robot", ROBOT, "--key", str(key_file)]
    common += ["--v-max", "0.5", "--timeout", "0.2", "--state", str(tmp_path / "state.json")]
    common += ["--output", "ros2", "--output", "print", "--ros2-namespace", "robot1"]
    modem = None
    with bridge_on(BRIDGE_KEY) as bridge:
        if transport == "zenoh":
            port = free_port()
            args = [*common, "--listen", f"tcp/127.0.0.1:{port}", "--ros2-connect", bridge.endpoint]
            tx_opts: dict[str, Any] = {"connect": [f"tcp/127.0.0.1:{port}"]}
        else:
            modem = NullModem(tmp_path / "tty")
            args = [*common, "--port", str(modem.a), "--connect", bridge.endpoint]
            tx_opts = {"port": str(modem.b)}
        proc: Listener = listener(args)
        try:
            with open_link(transport, ROBOT, key, options=tx_opts) as link:
                wait_for(lambda: link.status is not None, 15, "the robot's status")
                drive_until_published(link, bridge, 0.8, 0.2)
                wait_for(
                    lambda: [sp["reason"] for sp in proc.setpoints()][-1:] == ["watchdog"],
                    5,
                    "the watchdog stop",
                )
                wait_for(lambda: bridge.received()[-1].twist() == ZERO, 5, "the zero Twist")
            err = proc.stop()
            setpoints = proc.setpoints()
            samples = bridge.received()
        finally:
            if modem is not None:
                modem.unplug()
    assert (0.5, 0.0, 0.0, 0.0, 0.0, f32(0.2)) in [s.twist() for s in samples], err  # v clamped
    # setpoints applied before the bridge's subscription reached the output went nowhere;
    # from the first Twist on, one per setpoint (printed to 6 decimals)
    printed = [(sp["v"], 0.0, 0.0, 0.0, 0.0, sp["w"]) for sp in setpoints][-len(samples) :]
    assert [s.twist() for s in samples] == [pytest.approx(p, abs=1e-6) for p in printed]
    assert setpoints[-1]["reason"] == "watchdog" and samples[-1].twist() == ZERO
