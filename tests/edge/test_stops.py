"""Every stop reason of the safety supervisor sends a stop command within 200 ms.

Closed loop with real parts: the synthetic world rendered through the real bundle in
onnxruntime, commands over zenoh on 127.0.0.1 to the drivers' Receiver, whose applied
setpoints move the world's robot. Each fault is switched on while the robot drives.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from edge_runtime.config import SafetyConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.formats.bundle import Bundle
from nerfoot.net import free_port
from tests.edge.harness import Robot, receiver, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

STOPS = {"stop", "estop", "watchdog"}
DEADLINE_S = 0.2


@pytest.fixture
def running(
    world: SyntheticWorld, key_file: Path, loop_config: Callable[..., Any]
) -> Iterator[tuple[DaemonThread, Robot]]:
    port = free_port()
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(loop_config(port), context={"world": world})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="the robot driving")
        yield d, robot


def _stopped_within(robot: Robot, t0: float) -> float:
    sp = wait(lambda: robot.first(STOPS, t0), timeout=2.0, what="a stop")
    assert sp.reason != "watchdog", "the robot stopped by its own watchdog: the gateway was silent"
    print(f"fault -> stop applied by the robot: {(sp.t - t0) * 1e3:.0f} ms")
    return sp.t - t0


def test_stale_frame(running: tuple[DaemonThread, Robot], world: SyntheticWorld) -> None:
    d, robot = running
    t0 = time.monotonic()
    world.frozen.set()
    dt = _stopped_within(robot, t0)
    world.frozen.clear()
    budget = d.daemon.config.safety.frame_budget_ms / 1e3
    assert dt <= budget + DEADLINE_S
    assert d.daemon.channels["r1"].stop_reason is not None


def test_a_camera_back_from_a_stall_confirms_the_track_before_driving(
    running: tuple[DaemonThread, Robot], world: SyntheticWorld, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue 31's soak contact: after a camera came back, the gateway drove at once on a
    track extrapolated across the gap. Now the stall suspends the track and the robot waits
    for `confirm_frames` agreeing frames."""
    d, robot = running
    t0 = time.monotonic()
    world.frozen.set()
    _stopped_within(robot, t0)
    tracker = d.daemon.pipelines["cam0"].trackers["r1"]
    wait(lambda: not tracker.confirmed(), what="the track suspended")
    assert tracker.track is not None and tracker.track.vx == tracker.track.vy == 0.0
    registry = d.daemon.metrics.registry
    tentative = {"robot": "r1", "reason": "tentative_track"}
    before = registry.get_sample_value("nerfoot_edge_stops_total", tentative) or 0.0
    world.frozen.clear()
    t1 = time.monotonic()
    wait(lambda: robot.driving(t1), what="driving again")
    assert tracker.confirmed()
    assert (registry.get_sample_value("nerfoot_edge_stops_total", tentative) or 0.0) > before
    fields = [(getattr(r, "robot", None), getattr(r, "reason", None)) for r in caplog.records]
    assert ("r1", "tentative_track") in fields  # the structured fields of the JSON logs


def test_failing_frames_stop_then_recover(
    running: tuple[DaemonThread, Robot], world: SyntheticWorld
) -> None:
    d, robot = running
    t0 = time.monotonic()
    world.corrupt.set()  # every frame now raises inside the pipeline
    dt = _stopped_within(robot, t0)
    assert dt <= d.daemon.config.safety.frame_budget_ms / 1e3 + DEADLINE_S
    assert d.daemon.channels["r1"].stop_reason.value == "stale_frame"
    world.corrupt.clear()
    t1 = time.monotonic()
    wait(lambda: robot.driving(t1), what="driving again once frames are good")


def test_lost_track(running: tuple[DaemonThread, Robot], world: SyntheticWorld) -> None:
    d, robot = running
    t0 = time.monotonic()
    world.hidden.add("r1")
    assert _stopped_within(robot, t0) <= d.daemon.config.safety.track_loss_s + DEADLINE_S
    wait(lambda: d.daemon.channels["r1"].stop_reason is not None)
    assert d.daemon.channels["r1"].stop_reason.value == "lost_track"


def test_low_confidence(running: tuple[DaemonThread, Robot], world: SyntheticWorld) -> None:
    d, robot = running
    t0 = time.monotonic()
    world.faint.add("r1")
    assert _stopped_within(robot, t0) <= DEADLINE_S + 0.1  # one frame period + the stop
    wait(lambda: d.daemon.channels["r1"].stop_reason is not None)
    assert d.daemon.channels["r1"].stop_reason.value == "low_confidence"


def test_inference_overrun(running: tuple[DaemonThread, Robot]) -> None:
    d, robot = running
    t0 = time.monotonic()
    d.daemon.supervisor.config = SafetyConfig(
        **{**d.daemon.config.safety.model_dump(), "inference_budget_ms": 0.01}
    )
    assert _stopped_within(robot, t0) <= DEADLINE_S
    assert d.daemon.channels["r1"].stop_reason.value == "inference_overrun"


def test_transport_error(running: tuple[DaemonThread, Robot]) -> None:
    from drivers import TransportError

    d, robot = running
    link = d.daemon.channels["r1"].link
    original = link.send_velocity
    failed: list[float] = []

    def flaky(*args: Any) -> Any:
        if not failed:
            failed.append(time.monotonic())
            raise TransportError("injected: radio link dropped")
        return original(*args)

    link.send_velocity = flaky  # type: ignore[method-assign]
    wait(lambda: failed, what="the injected failure")
    assert _stopped_within(robot, failed[0]) <= DEADLINE_S
    assert d.daemon.metrics.stops.labels("r1", "transport_error")._value.get() >= 1


def test_estop_request_on_zenoh(
    world: SyntheticWorld, key_file: Path, loop_config: Callable[..., Any]
) -> None:
    import zenoh

    port, bus_port = free_port(), free_port()
    zc = zenoh.Config()
    zc.insert_json5("mode", '"peer"')
    zc.insert_json5("scouting/multicast/enabled", "false")
    zc.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{bus_port}"]))
    cfg = loop_config(port)
    cfg = cfg.model_copy(
        update={
            "zenoh": cfg.zenoh.model_copy(
                update={"enabled": True, "connect": [f"tcp/127.0.0.1:{bus_port}"]}
            )
        }
    )
    with (
        zenoh.open(zc) as operator,
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="the robot driving")
        status: list[Any] = []
        sub = operator.declare_subscriber("nerfoot/r1/edge/status", status.append)
        time.sleep(0.3)  # let the daemon's session connect and subscribe
        t0 = time.monotonic()
        operator.put("nerfoot/r1/estop", "stop")
        sp = wait(lambda: robot.first({"estop"}, t0), timeout=2.0, what="an e-stop")
        assert sp.t - t0 <= DEADLINE_S
        assert not robot.driving(sp.t + 0.05)
        wait(lambda: status and json.loads(status[-1].payload.to_bytes())["estop"], what="status")
        assert json.loads(status[-1].payload.to_bytes())["robot"] == "r1"
        sub.undeclare()
        # the bus calls this for an operator-signed clear only (tests/edge/test_bus.py):
        # a reset, and the robot waits for a new goal
        d.call(d.daemon._on_estop, "r1", False)
        wait(lambda: d.daemon.estop["r1"] is False, what="the clear")
        t_clear = time.monotonic()
        time.sleep(0.3)
        assert not robot.driving(t_clear)
        d.call(d.daemon._on_goal, "r1", {"camera": "cam0", "waypoints": [[2.5, 0.0]]})
        wait(lambda: robot.driving(t_clear), what="driving again after a new goal")


def test_bad_bundle_keeps_robot_stopped(
    bundle: Bundle,
    tmp_path: Path,
    key_file: Path,
    loop_config: Callable[..., Any],
    world: SyntheticWorld,
) -> None:
    import shutil

    bad = tmp_path / "bundle"
    shutil.copytree(bundle.root, bad)
    (bad / "model.int8.onnx").write_bytes(b"tampered")
    port = free_port()
    cfg = loop_config(port, bundle__path=str(bad))
    with receiver("r1", key_file, port, world) as robot:
        t0 = time.monotonic()
        with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
            sp = wait(lambda: robot.first({"stop"}, t0), timeout=3.0, what="a stop")
            assert "sha256 mismatch" in (d.daemon.bundle_error or "")
            time.sleep(0.5)
            assert not robot.driving(t0)
            assert robot.first({"watchdog"}, sp.t) is None  # stops keep coming: never silence
        assert d.daemon.status()["bundle"]["ok"] is False


def test_a_bundle_not_signed_by_the_trusted_key_keeps_robot_stopped(
    bundle: Bundle,
    tmp_path: Path,
    key_file: Path,
    loop_config: Callable[..., Any],
    world: SyntheticWorld,
) -> None:
    """With `bundle.public_key`, a bundle signed by someone else is `bundle_invalid`, and
    the trusted signer's bundle drives (issue 29)."""
    import shutil

    from nerfoot.formats.signature import sign_bundle, write_signing_key

    signed = shutil.copytree(bundle.root, tmp_path / "bundle")
    trusted = write_signing_key(tmp_path / "trusted.key")
    write_signing_key(tmp_path / "intruder.key")
    sign_bundle(signed, tmp_path / "intruder.key")
    port = free_port()
    cfg = loop_config(port, bundle__path=str(signed), bundle__public_key=str(trusted))
    with receiver("r1", key_file, port, world) as robot:
        t0 = time.monotonic()
        with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
            wait(lambda: robot.first({"stop"}, t0), timeout=3.0, what="a stop")
            assert "signed by another key" in (d.daemon.bundle_error or "")
            time.sleep(0.3)
            assert not robot.driving(t0)
        sign_bundle(signed, tmp_path / "trusted.key")
        t1 = time.monotonic()
        with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
            wait(lambda: robot.driving(t1), what="driving on the trusted bundle")
            assert d.daemon.status()["bundle"]["signed_by"] == trusted.read_text().strip()
