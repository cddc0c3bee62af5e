"""The gateway never drives blind (issue 25, findings 3, 6, 7, 8).

Closed loop with real parts: the synthetic camera through the real bundle in onnxruntime,
commands over zenoh on 127.0.0.1 to the drivers' Receiver. Each test breaks what the
gateway sees of the robot (a frozen picture, a robot that does not move, NaN from
perception, a robot that refuses every frame, a robot that never answers) and checks
that the robot is stopped for the right reason, and that /status and the metrics say so.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pytest
from prometheus_client import generate_latest

from drivers import load_key, open_link
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.perception.segmenter import Segmenter
from edge_runtime.pipeline import CameraPipeline, Perception
from edge_runtime.sources.base import Frame, Image
from edge_runtime.sources.synthetic_render import SyntheticSource
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import link_options, receiver, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

STOPS = {"stop", "estop"}
DEADLINE_S = 0.2  # from the fault to the stop applied by the robot, beyond the budget


def _metric(d: DaemonThread, line: str) -> bool:
    return line in generate_latest(d.daemon.metrics.registry).decode()


class FreezingSource(SyntheticSource):
    """The synthetic camera, handing back its last picture while `context["freeze"]` is
    set: a stuck encoder or decoder (every read is "fresh" to the gateway)."""

    _last: Image | None = None

    def read(self) -> Image | None:
        """The world now, or the last picture again while frozen."""
        freeze: threading.Event = self.context["freeze"]
        if not freeze.is_set() or self._last is None:
            self._last = super().read()
        return self._last


def test_a_frozen_picture_is_stale(
    world: SyntheticWorld,
    key_file: Path,
    loop_config: Callable[..., EdgeConfig],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from edge_runtime.sources import base

    monkeypatch.setitem(base.SOURCES, "synthetic", f"{__name__}:FreezingSource")
    freeze = threading.Event()
    port = free_port()
    cfg = loop_config(port)
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(cfg, context={"world": world, "freeze": freeze})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="the robot driving")
        t0 = time.monotonic()
        freeze.set()
        sp = wait(lambda: robot.first(STOPS, t0), timeout=2.0, what="a stop")
        print(f"frozen picture -> stop applied by the robot: {(sp.t - t0) * 1e3:.0f} ms")
        assert sp.t - t0 <= cfg.safety.frame_budget_ms / 1e3 + DEADLINE_S
        assert d.daemon.channels["r1"].stop_reason.value == "stale_frame"  # type: ignore[union-attr]
        time.sleep(0.3)
        assert not robot.driving(sp.t + 0.05)
        status = d.daemon.status()
        assert status["cameras"]["cam0"]["repeats"] > 0
        assert _metric(d, 'nerfoot_edge_camera_repeats_total{camera="cam0"}')
        freeze.clear()  # the camera comes back (sensor noise: never the same picture)
        t1 = time.monotonic()
        wait(lambda: robot.driving(t1), what="driving again")


def test_a_robot_that_does_not_move_is_a_motion_mismatch(
    world: SyntheticWorld, key_file: Path, loop_config: Callable[..., EdgeConfig]
) -> None:
    port = free_port()
    # the receiver applies the commands, but they move nothing: wheels off the ground
    with (
        receiver("r1", key_file, port, world=None) as robot,
        DaemonThread(EdgeDaemon(loop_config(port), context={"world": world})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="velocity commands")
        t_drive = next(sp.t for sp in robot.since(0.0) if sp.reason == "command")
        reason = wait(
            lambda: (
                d.daemon.status()["robots"]["r1"]["motion_mismatch"]
                and d.daemon.channels["r1"].stop_reason
            ),
            timeout=5.0,
            what="a motion_mismatch stop",
        )
        assert reason.value == "motion_mismatch"
        t_stop = time.monotonic()
        print(f"wheels off the ground -> motion_mismatch after {t_stop - t_drive:.2f} s of driving")
        time.sleep(0.3)
        assert not robot.driving(t_stop)  # held for a window, not one frame


def _corrupt_observations(
    pipe: CameraPipeline, change: Mapping[str, Any], on: threading.Event
) -> None:
    """Perception hands out `change`d observations while `on` is set."""
    perceive = pipe.perceive

    def corrupted(seg: Segmenter, frame: Frame, hints: Mapping[str, float | None]) -> Perception:
        per = perceive(seg, frame, hints)
        if not on.is_set():
            return per
        fields: dict[str, Any] = {}
        for name, value in change.items():
            fields[name] = value(per.observations[0]) if callable(value) else value
        observations = [dataclasses.replace(o, **fields) for o in per.observations]
        return dataclasses.replace(per, observations=observations)

    pipe.perceive = corrupted  # type: ignore[method-assign]


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"confidence": math.nan}, "low_confidence"),
        ({"pose": lambda o: Pose2D(math.nan, o.pose.y, o.pose.yaw)}, "lost_track"),
        ({"pose": lambda o: Pose2D(o.pose.x, o.pose.y, math.inf)}, "lost_track"),
    ],
    ids=["nan_confidence", "nan_x", "inf_yaw"],
)
def test_nan_from_perception_stops_the_robot(
    change: Mapping[str, Any],
    reason: str,
    world: SyntheticWorld,
    key_file: Path,
    loop_config: Callable[..., EdgeConfig],
) -> None:
    port = free_port()
    on = threading.Event()
    cfg = loop_config(port)
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d,
    ):
        _corrupt_observations(d.daemon.pipelines["cam0"], change, on)
        wait(lambda: robot.driving(0.0), what="the robot driving")
        t0 = time.monotonic()
        on.set()
        sp = wait(lambda: robot.first(STOPS, t0), timeout=2.0, what="a stop")
        assert sp.t - t0 <= cfg.safety.track_loss_s + DEADLINE_S
        wait(lambda: d.daemon.channels["r1"].stop_reason is not None)
        assert d.daemon.channels["r1"].stop_reason.value == reason  # type: ignore[union-attr]
        time.sleep(0.5)
        assert not robot.driving(sp.t + 0.05)


def test_a_robot_that_rejects_every_frame_is_shown_and_stopped(
    world: SyntheticWorld, key_file: Path, loop_config: Callable[..., EdgeConfig]
) -> None:
    """A gateway clock 30 days fast, then corrected: the robot accepted a counter a month
    ahead, so every later frame, stops included, is a replay to it (finding 7)."""
    port = free_port()
    with receiver("r1", key_file, port, world) as robot:
        ahead = open_link("zenoh", "r1", load_key(key_file), options=link_options(port))
        try:
            ahead._counter._anchor_us += 30 * 86_400 * 10**6  # the clock that ran ahead
            wait(lambda: ahead.send_stop() and robot.first({"stop"}, 0.0), what="accepted")
        finally:
            ahead.close()
        t0 = time.monotonic()
        with DaemonThread(EdgeDaemon(loop_config(port), context={"world": world})) as d:
            state = wait(
                # the acknowledgement ahead of ours may show before a status that counts
                # the rejections: wait for both
                lambda: (
                    (r := d.daemon.status()["robots"]["r1"])["robot_rejects"]
                    and r["robot_rejected"]
                    and r
                ),
                timeout=3.0,
                what="robot_rejects in /status",
            )
            assert state["stopped"] == "robot_rejects"
            assert state["robot_state"] == "stopped" and state["robot_rejected"] > 0
            assert _metric(d, 'nerfoot_edge_robot_rejects{robot="r1"} 1.0')
            velocities = _sent_velocities(d)  # those sent before the robot's first status
            time.sleep(0.5)
            assert d.daemon.channels["r1"].stop_reason.value == "robot_rejects"  # type: ignore[union-attr]
            assert _sent_velocities(d) == velocities  # no more tries on a robot that refuses
        assert robot.since(t0) == []  # nothing of this gateway was applied


def _sent_velocities(d: DaemonThread) -> float:
    value: float = d.daemon.metrics.commands.labels("r1", "velocity")._value.get()
    return value


def test_a_robot_that_never_acknowledges_is_link_delay(
    world: SyntheticWorld, loop_config: Callable[..., EdgeConfig]
) -> None:
    cfg = loop_config(free_port())  # nobody listens there: frames go out, nothing answers
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(
            lambda: (
                d.daemon.channels["r1"].stop_reason is not None
                and d.daemon.channels["r1"].stop_reason.value == "link_delay"
            ),
            timeout=3.0,
            what="a link_delay stop",
        )
        # no velocity before the robot's first acknowledgement, and the stops go unanswered
        wait(
            lambda: d.daemon.status()["robots"]["r1"]["unacked_ms"] > cfg.safety.ack_timeout_ms,
            timeout=3.0,
            what="unacknowledged stops",
        )
        state = d.daemon.status()["robots"]["r1"]
        assert state["robot_state"] is None and state["robot_rejects"] is False
        assert _sent_velocities(d) == 0
        assert d.daemon.channels["r1"].stop_reason.value == "link_delay"  # type: ignore[union-attr]


def test_acknowledged_stops_are_not_unacknowledged(
    world: SyntheticWorld, key_file: Path, loop_config: Callable[..., EdgeConfig]
) -> None:
    """A stopped robot is still sent stops every 100 ms, so acknowledgements keep flowing:
    a robot that is parked is never mistaken for a late link."""
    port = free_port()
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(loop_config(port), context={"world": world})) as d,
    ):
        wait(lambda: robot.driving(0.0), what="the robot driving")
        assert d.daemon.planning is not None
        # no goal: the robot is parked for good (a goal where it stands can be re-entered
        # when it rolls out of the tolerance while braking, and then it moves again)
        d.call(d.daemon.planning.clear_goals, "r1")
        wait(
            lambda: (
                d.daemon.status()["robots"]["r1"]["stopped"] == "no_goal"
                and d.daemon.status()["robots"]["r1"]["robot_state"] == "stopped"
            ),
            what="no_goal, and the robot saying it stopped",
        )
        worst = 0.0
        for _ in range(40):
            state = d.daemon.status()["robots"]["r1"]
            worst = max(worst, state["unacked_ms"])
            assert state["stopped"] == "no_goal" and state["robot_state"] == "stopped"
            time.sleep(0.025)
        assert worst < d.daemon.config.safety.ack_timeout_ms / 2
