"""Issue 25's acceptance run: the whole command path over zenoh, attacked by a process that
holds no key.

A site's zenoh router on 127.0.0.1 (a session of this test), a `nerfoot robot listen --state`
child process as the robot, the gateway daemon with its bus and an operator key, and a
synthetic camera that sees the robot move as the robot's process applies setpoints. An
attacker child process, holding neither key, records the gateway's frames off the router,
puts `clear` on the e-stop key, puts an unsigned goal, and replays what it recorded, before
and after the robot's receiver is killed and restarted. None of it moves the robot, and the
robot stays e-stopped across its reboot; the operator's signed clear and goal then do.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from drivers import generate_key, write_key
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.net import free_port
from tests.drivers.conftest import Listener
from tests.edge.harness import wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

ROBOT = "r1"

# The attacker: no key, only zenoh. `record SECONDS FILE` keeps every command frame the
# gateway puts; `attack FILE` puts a clear, an unsigned goal, and replays the recording.
_ATTACKER = """
import json, sys, time, zenoh
endpoint, action, path = sys.argv[1], sys.argv[2], sys.argv[-1]
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
with zenoh.open(conf) as session:
    if action == "record":
        frames = []
        sub = session.declare_subscriber(
            "nerfoot/r1/cmd", lambda s: frames.append(s.payload.to_bytes().hex())
        )
        time.sleep(float(sys.argv[3]))
        sub.undeclare()
        open(path, "w").write(json.dumps(frames))
    else:
        time.sleep(0.5)
        session.put("nerfoot/r1/estop", "clear")
        goal = {"camera": "cam0", "waypoints": [[2.5, 0.0]]}
        session.put("nerfoot/r1/goal", json.dumps(goal))
        for frame in json.loads(open(path).read()):
            session.put("nerfoot/r1/cmd", bytes.fromhex(frame))
            time.sleep(0.005)
        time.sleep(0.5)
"""


def _attacker(endpoint: str, *args: str) -> None:
    """Run the keyless attacker to completion."""
    subprocess.run(
        [sys.executable, "-c", _ATTACKER, endpoint, *args], check=True, timeout=60, text=True
    )


def _nerfoot(*args: str) -> None:
    """A `nerfoot` command as a child process (the operator's own tools)."""
    subprocess.run([sys.executable, "-m", "nerfoot.cli", "-q", *args], check=True, timeout=60)


class _Pump:
    """Moves the synthetic robot as the robot process's printed setpoints say."""

    def __init__(self, world: SyntheticWorld) -> None:
        self.world = world
        self.robot: Listener | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        seen = 0
        while not self._stop.wait(0.005):
            robot = self.robot
            if robot is None:
                continue
            points = robot.setpoints()
            if len(points) < seen:
                seen = 0
            for sp in points[seen:]:
                self.world.apply(ROBOT, sp["v"], sp["w"])
            seen = len(points)

    def attach(self, robot: Listener | None) -> None:
        """Follow `robot` (None: the robot process is gone, the robot stands)."""
        self.robot = robot
        if robot is None:
            self.world.apply(ROBOT, 0.0, 0.0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)


@pytest.fixture
def router() -> Iterator[str]:
    """A zenoh router on 127.0.0.1: every party is its client, as on a site."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    with zenoh.open(conf):
        yield endpoint


def _robot(key_file: Path, state: Path, endpoint: str) -> Listener:
    return Listener(
        [
            *("--transport", "zenoh", "--robot", ROBOT, "--key", str(key_file)),
            *("--mode", "client", "--connect", endpoint, "--state", str(state)),
            *("--timeout", "0.4"),
        ]
    )


def _moving_after(robot: Listener, after: float) -> list[Any]:
    """Velocity setpoints the robot applied after `after` (monotonic seconds: the robot
    process prints its monotonic clock, which is this process's clock on one host)."""
    return [
        s
        for s in robot.setpoints()
        if s["reason"] == "command" and s["t"] > after and abs(s["v"]) > 1e-3
    ]


def test_a_keyless_process_never_releases_replays_or_steers(
    router: str,
    tmp_path: Path,
    key_file: Path,
    world: SyntheticWorld,
    loop_config: Callable[..., EdgeConfig],
) -> None:
    operator_key = tmp_path / "operator.key"
    write_key(operator_key, generate_key())
    state = tmp_path / "receiver.json"
    cfg = loop_config(0)
    robot_cfg = cfg.robots[ROBOT].model_copy(
        update={"options": {"mode": "client", "connect": [router]}}
    )
    cfg = cfg.model_copy(
        update={
            "robots": {ROBOT: robot_cfg},
            "zenoh": cfg.zenoh.model_copy(
                update={
                    "enabled": True,
                    "mode": "client",
                    "connect": [router],
                    "operator_key_file": operator_key,
                }
            ),
            "state_dir": tmp_path / "edge-state",
        }
    )
    pump = _Pump(world)
    robot = _robot(key_file, state, router)
    pump.attach(robot)
    estop = ("estop", ROBOT, "--mode", "client", "--connect", router)
    try:
        with DaemonThread(EdgeDaemon(cfg, context={"world": world})) as d:
            wait(lambda: _moving_after(robot, 0.0), timeout=30, what="the robot driving")
            recording = tmp_path / "recorded.json"
            _attacker(router, "record", "1.5", str(recording))
            assert len(json.loads(recording.read_text())) > 10, "the attacker heard the gateway"

            _nerfoot(*estop)  # unsigned: stopping is always allowed
            wait(lambda: d.daemon.estop[ROBOT], what="the daemon's e-stop latch")
            wait(
                lambda: any(s["reason"] == "estop" for s in robot.setpoints()),
                what="the robot's e-stop",
            )
            t_estop = time.monotonic()

            _attacker(router, "attack", str(recording))
            assert d.daemon.estop[ROBOT], "an unsigned clear released the e-stop"
            assert not _moving_after(robot, t_estop), "the robot moved while e-stopped"
            assert "replay" in robot.rejections()
            rejected = d.daemon.bus.rejected[ROBOT] if d.daemon.bus else {}
            # the goal is refused and counted; the unsigned clear only latched again
            assert sum(rejected.values()) >= 1, rejected

            # the robot reboots: killed, restarted on the same state file
            robot.proc.kill()
            robot.proc.wait(10)
            pump.attach(None)
            robot = _robot(key_file, state, router)
            pump.attach(robot)
            wait(
                lambda: d.daemon.robot_status(ROBOT, time.monotonic())["robot_state"] == "estopped",
                timeout=30,
                what="the rebooted robot's status",
            )
            t_boot = time.monotonic()
            _attacker(router, "attack", str(recording))
            assert not _moving_after(robot, t_boot), "a replay moved the rebooted robot"
            assert d.daemon.robot_status(ROBOT, time.monotonic())["robot_state"] == "estopped"
            assert d.daemon.estop[ROBOT]

            # the operator's signed clear resets, and only a new signed goal drives
            _nerfoot(*estop, "--clear", "--key", str(operator_key))
            wait(lambda: not d.daemon.estop[ROBOT], what="the signed clear")
            t_clear = time.monotonic()
            time.sleep(0.5)
            assert not _moving_after(robot, t_clear), "a reset moved the robot"
            _nerfoot(
                *("goal", ROBOT, "--camera", "cam0", "--waypoints", "2.5,0"),
                *("--mode", "client", "--connect", router, "--key", str(operator_key)),
            )
            wait(
                lambda: _moving_after(robot, t_clear),
                timeout=20,
                what="driving after the signed goal",
            )
    finally:
        pump.close()
        if robot.proc.poll() is None:
            robot.stop()
