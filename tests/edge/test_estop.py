"""An e-stop that only an operator can release (issue 25, finding 1; ISO 13850).

Closed loop with real parts: the synthetic camera through the real bundle, commands over
zenoh on 127.0.0.1 to the drivers' Receiver, whose setpoints move the world's robot. The
bus calls `_on_estop(rid, True)` for any e-stop request and `_on_estop(rid, False)` only
for an operator-signed clear (tests/edge/test_bus.py); here the daemon is called directly.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from drivers.state import default_state_dir
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.estop import EstopLatches, estop_path
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.net import free_port
from tests.edge.harness import Robot, receiver, wait

pytestmark = pytest.mark.gateway


def _sent(d: DaemonThread, kind: str) -> float:
    value: float = d.daemon.metrics.commands.labels("r1", kind)._value.get()
    return value


# ---- the latch file ---------------------------------------------------------------------


def test_latches_persist_and_clear(tmp_path: Path) -> None:
    path = tmp_path / "state" / "estop.json"
    latches = EstopLatches(path, ["r1", "r2"])
    assert not latches.latched("r1")
    latches.latch("r1")
    latches.save()
    assert EstopLatches(path, ["r1", "r2"]).latched("r1")  # a restart remembers it
    epoch = latches.epoch("r1")
    latches.latch("r1")  # a newer e-stop before the clear is done
    assert not latches.clear("r1", epoch) and latches.latched("r1")
    assert latches.clear("r1", latches.epoch("r1")) and not latches.latched("r1")
    assert json.loads(path.read_text()) == {"latched": []}
    assert not EstopLatches(path, ["r1"]).latched("r1")


def test_a_robot_out_of_the_config_keeps_its_latch(tmp_path: Path) -> None:
    path = tmp_path / "estop.json"
    path.write_text('{"latched": ["gone"]}')
    latches = EstopLatches(path, ["r1"])
    latches.latch("r1")
    latches.save()
    assert json.loads(path.read_text()) == {"latched": ["gone", "r1"]}


@pytest.mark.parametrize("text", ["{not json", '{"latched": "r1"}', "[1]"])
def test_an_unreadable_latch_file_latches_every_robot(tmp_path: Path, text: str) -> None:
    path = tmp_path / "estop.json"
    path.write_text(text)
    latches = EstopLatches(path, ["r1", "r2"])
    assert latches.latched("r1") and latches.latched("r2")


def test_the_default_folder_is_the_state_dir() -> None:
    assert estop_path(None) == default_state_dir() / "estop.json"
    assert estop_path(Path("/srv/nerfoot")) == Path("/srv/nerfoot/estop.json")


# ---- in closed loop ---------------------------------------------------------------------


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture
def robot(world: SyntheticWorld, key_file: Path, port: int) -> Iterator[Robot]:
    with receiver("r1", key_file, port, world) as r:
        yield r


@pytest.fixture
def cfg(loop_config: Callable[..., EdgeConfig], port: int, tmp_path: Path) -> EdgeConfig:
    return loop_config(port, state_dir=str(tmp_path / "state"))


def _estopped(d: DaemonThread, robot: Robot) -> float:
    """Latch the e-stop; returns when the robot applied it."""
    t0 = time.monotonic()
    d.call(d.daemon._on_estop, "r1", True)
    return float(wait(lambda: robot.first({"estop"}, t0), timeout=2.0, what="an e-stop").t)


@pytest.mark.slow
def test_routine_stops_never_release_an_estop(
    cfg: EdgeConfig, robot: Robot, world: SyntheticWorld
) -> None:
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(lambda: robot.driving(0.0), what="the robot driving")
        t_estop = _estopped(d, robot)
        stops, velocities = _sent(d, "stop"), _sent(d, "velocity")

        def only_estops(after: str) -> None:
            reasons = {sp.reason for sp in robot.since(t_estop)}
            assert reasons == {"estop"}, f"after {after}: the robot applied {reasons}"

        time.sleep(0.3)  # frames keep coming: the per-frame path
        only_estops("frames")
        bundle = d.daemon.bundle
        d.daemon.bundle = None  # bundle_invalid
        time.sleep(0.3)
        d.daemon.bundle = bundle
        only_estops("bundle_invalid")
        world.frozen.set()  # stale frames, then a stall
        time.sleep(0.4)
        world.frozen.clear()
        only_estops("stale frames")
        here = world.poses()["r1"]  # a goal where it stands: the planner would stop it
        d.call(d.daemon._on_goal, "r1", {"camera": "cam0", "waypoints": [[here.x, here.y]]})
        time.sleep(0.3)
        only_estops("a planner stop")
        assert len(robot.since(t_estop)) >= 10  # the e-stop is re-sent on every tick
        assert (_sent(d, "stop"), _sent(d, "velocity")) == (stops, velocities)
        assert d.daemon.status()["robots"]["r1"]["stopped"] == "estop"
    assert set(sp.reason for sp in robot.since(t_estop)) == {"estop"}  # the shutdown too


@pytest.mark.slow
def test_a_restarted_daemon_sends_estop_first(
    cfg: EdgeConfig, robot: Robot, world: SyntheticWorld
) -> None:
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(lambda: robot.driving(0.0), what="the robot driving")
        _estopped(d, robot)
        path = estop_path(cfg.state_dir)
        wait(lambda: path.exists() and "r1" in path.read_text(), what="the latch on disk")
    t_restart = time.monotonic()
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        first = wait(lambda: robot.since(t_restart), what="the first command")[0]
        assert first.reason == "estop"
        time.sleep(0.5)
        assert set(sp.reason for sp in robot.since(t_restart)) == {"estop"}
        assert _sent(d, "stop") == _sent(d, "velocity") == 0
        assert d.daemon.status()["robots"]["r1"]["estop"] is True


@pytest.mark.slow
def test_clear_sends_reset_and_the_robot_waits_for_a_new_goal(
    cfg: EdgeConfig, robot: Robot, world: SyntheticWorld
) -> None:
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(lambda: robot.driving(0.0), what="the robot driving")
        _estopped(d, robot)

        def clear_then_estop() -> None:  # a clear overtaken by a newer e-stop request
            d.daemon._on_estop("r1", False)
            d.daemon._on_estop("r1", True)

        d.call(clear_then_estop)
        time.sleep(0.3)
        assert d.daemon.estop["r1"] is True and _sent(d, "reset") == 0

        d.call(d.daemon._on_estop, "r1", False)  # the operator's verified clear
        wait(lambda: _sent(d, "reset") == 1, what="a reset")
        t_clear = time.monotonic()
        assert json.loads(estop_path(cfg.state_dir).read_text()) == {"latched": []}
        time.sleep(0.5)
        assert not robot.driving(t_clear)  # a reset moves nothing by itself
        assert d.daemon.status()["robots"]["r1"]["stopped"] == "no_goal"
        goal: Any = {"camera": "cam0", "waypoints": [[2.5, 0.0]]}
        d.call(d.daemon._on_goal, "r1", goal)
        wait(lambda: robot.driving(t_clear), what="driving once a new goal arrived")
        assert _sent(d, "reset") == 1


@pytest.mark.slow
def test_a_goal_that_raises_does_not_end_the_handler(
    cfg: EdgeConfig, robot: Robot, world: SyntheticWorld
) -> None:
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(lambda: robot.driving(0.0), what="the robot driving")
        errors: list[BaseException] = []
        d.loop.set_exception_handler(lambda _loop, ctx: errors.append(ctx.get("exception")))
        for bad in ({"camera": "cam0", "waypoints": [[1.0, 0.0]], "yaw": float("nan")}, None):
            d.call(d.daemon._on_goal, "r1", bad)
        time.sleep(0.2)
        assert errors == []
        assert robot.driving(time.monotonic() - 0.15)  # still driving to its goal


@pytest.mark.slow
def test_clear_releases_a_robot_estopped_elsewhere(
    cfg: EdgeConfig, robot: Robot, world: SyntheticWorld
) -> None:
    """A robot whose own latch survived (its state file) while this gateway's did not
    (another gateway machine): the operator's clear must still reach it."""
    with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
        wait(lambda: robot.driving(0.0), what="the robot driving")
        d.call(d.daemon._on_estop, "r1", False)  # nothing latched anywhere: nothing sent
        time.sleep(0.2)
        assert _sent(d, "reset") == 0
        monitor = d.daemon._ack_monitors["r1"]
        judge = monitor.update  # the robot's signed status says it is e-stopped
        monitor.update = lambda *a: dataclasses.replace(judge(*a), state="estopped")  # type: ignore[method-assign]
        wait(lambda: d.daemon.status()["robots"]["r1"]["robot_state"] == "estopped")
        d.call(d.daemon._on_estop, "r1", False)
        wait(lambda: _sent(d, "reset") == 1, what="a reset")
        assert d.daemon.status()["robots"]["r1"]["stopped"] == "no_goal"
