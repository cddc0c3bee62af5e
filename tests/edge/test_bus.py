"""The daemon's zenoh bus over real zenoh on 127.0.0.1: only verified, fresh operator
messages release an e-stop or set a goal; anything else on the e-stop key latches.

Operators are other processes (`python -m nerfoot.cli estop/goal`, or a bare zenoh put),
so nothing is shared with the bus but the network. Findings 1, 5, 8 and 11 of issue 25.
"""

from __future__ import annotations

import asyncio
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
from drivers.operator import MAX_SKEW_S, OperatorKind, OperatorSigner, encode_frame
from edge_runtime.bus import BEFORE_ESTOP, NO_KEY, STATE_FILE, EdgeBus
from edge_runtime.config import ZenohConfig
from edge_runtime.metrics import EdgeMetrics
from nerfoot.cli.cmd_bench_transport import free_port

pytestmark = pytest.mark.gateway

ROBOT = "r1"
BIG = 2_400_000  # bytes: the goal that blocked the loop for 0.3 s (finding 11)
LOOP_GAP_S = 0.05  # the loop's longest pause allowed while big payloads arrive: 1/6 of 0.3 s

PUT = """
import sys, time, zenoh
endpoint, key_expr, payload = sys.argv[1], sys.argv[2], bytes.fromhex(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", '["' + endpoint + '"]')
with zenoh.open(conf) as session:
    pub = session.declare_publisher(key_expr)
    deadline = time.monotonic() + 10
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    pub.put(payload)
"""
"""A keyless operator: a bare zenoh session in its own process puts raw bytes."""


class LoopThread:
    """An asyncio loop on a thread of its own that records the bus's deliveries and the
    longest pause between ticks of a 1 ms timer (how long anything blocked it)."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.goals: list[Any] = []
        self.estops: list[bool] = []
        self.max_gap_s = 0.0
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self._ticker = asyncio.run_coroutine_threadsafe(self._tick(), self.loop)

    async def _tick(self) -> None:
        last = time.monotonic()
        while True:
            await asyncio.sleep(0.001)
            now = time.monotonic()
            self.max_gap_s, last = max(self.max_gap_s, now - last), now

    def on_goal(self, rid: str, obj: Any) -> None:
        """EdgeBus's goal callback."""
        assert rid == ROBOT
        self.goals.append(obj)

    def on_estop(self, rid: str, active: bool) -> None:
        """EdgeBus's e-stop callback."""
        assert rid == ROBOT
        self.estops.append(active)

    def close(self) -> None:
        """Stop and close the loop."""
        self._ticker.cancel()
        asyncio.run_coroutine_threadsafe(asyncio.sleep(0), self.loop).result(timeout=5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=5)
        self.loop.close()


def wait(predicate: Callable[[], Any], what: str, timeout: float = 10.0) -> Any:
    """Poll until `predicate` is truthy; fail after `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.01)
    pytest.fail(f"timed out waiting for {what}")


class Rig:
    """An EdgeBus listening on 127.0.0.1, its loop, and ways for operators to reach it."""

    def __init__(self, tmp_path: Path) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.state_dir = tmp_path / "state"
        self.key = generate_key()
        self.key_file = tmp_path / "operator.key"
        write_key(self.key_file, self.key)
        self.loop = LoopThread()
        self.metrics = EdgeMetrics(dict)
        self.bus: EdgeBus | None = None
        self._session: Any = None

    def open_bus(self, *, with_key: bool = True) -> EdgeBus:
        """(Re)open the bus on the same port and state folder."""
        if self.bus is not None:
            self.bus.close()
        config = ZenohConfig(
            listen=[self.endpoint], operator_key_file=self.key_file if with_key else None
        )
        self.bus = EdgeBus(
            config,
            [ROBOT],
            self.loop.loop,
            self.loop.on_goal,
            self.loop.on_estop,
            state_dir=self.state_dir,
            metrics=self.metrics,
        )
        return self.bus

    def rejected(self, reason: str) -> int:
        """How often the bus refused for `reason`."""
        assert self.bus is not None
        return self.bus.rejected[ROBOT][reason]

    def counted(self, reason: str) -> float:
        """The metric of refusals for `reason`."""
        value = self.metrics.registry.get_sample_value(
            "nerfoot_edge_operator_rejected_total", {"robot": ROBOT, "reason": reason}
        )
        return value or 0.0

    def cli(self, *args: str) -> subprocess.CompletedProcess[str]:
        """`nerfoot ...` in a child process, connected to the bus."""
        cmd = [sys.executable, "-m", "nerfoot.cli", "-q", *args]
        cmd += ["--connect", self.endpoint, "--wait", "10"]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)

    def keyless_put(self, suffix: str, payload: bytes) -> None:
        """A bare zenoh put from a child process holding no key."""
        key_expr = f"nerfoot/{ROBOT}/{suffix}"
        args = [sys.executable, "-c", PUT, self.endpoint, key_expr, payload.hex()]
        subprocess.run(args, check=True, timeout=60)

    def put(self, suffix: str, payload: bytes) -> None:
        """A put from a session in this process (recorded frames, replays, big payloads)."""
        if self._session is None:
            conf = zenoh.Config()
            conf.insert_json5("mode", '"peer"')
            conf.insert_json5("scouting/multicast/enabled", "false")
            conf.insert_json5("connect/endpoints", f'["{self.endpoint}"]')
            self._session = zenoh.open(conf)
        pub = self._session.declare_publisher(f"nerfoot/{ROBOT}/{suffix}")
        wait(lambda: pub.matching_status.matching, "the bus's subscriber")
        pub.put(payload)
        pub.undeclare()

    def close(self) -> None:
        """Close sessions, bus and loop."""
        if self._session is not None:
            self._session.close()
        if self.bus is not None:
            self.bus.close()
        self.loop.close()


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    """A bus with an operator key, listening on a free loopback port."""
    r = Rig(tmp_path)
    r.open_bus()
    yield r
    r.close()


def signed(rig: Rig, kind: OperatorKind, payload: bytes = b"", *, age_s: float = 0.0) -> bytes:
    """A frame under the rig's operator key, signed `age_s` ago."""
    us = int((time.time() - age_s) * 1e6)
    return encode_frame(rig.key, ROBOT, kind, session=1, seq=us, t_us=us, payload=payload)


def test_a_keyless_process_cannot_release_an_estop_or_set_a_goal(rig: Rig) -> None:
    done = rig.cli("estop", ROBOT)
    assert done.returncode == 0, done.stderr
    wait(lambda: rig.loop.estops == [True], "the plain e-stop")
    rig.keyless_put("estop", b"clear")
    rig.keyless_put("goal", b'{"camera": "cam0", "waypoints": [[1.0, 2.0]]}')
    wait(lambda: len(rig.loop.estops) >= 2, "the unsigned clear")
    wait(lambda: rig.rejected("malformed") == 1, "the unsigned goal refused")
    assert all(rig.loop.estops), "an unsigned clear released the e-stop"
    assert rig.loop.goals == []
    assert rig.counted("malformed") == 1
    refused = rig.cli("estop", ROBOT, "--clear")
    assert refused.returncode == 2 and "--key" in refused.stderr


def test_signed_clear_and_goal_from_the_cli_are_delivered(rig: Rig) -> None:
    rig.put("estop", b"stop")
    wait(lambda: rig.loop.estops == [True], "the e-stop")
    time.sleep(0.01)  # the clear is signed after the e-stop arrived
    done = rig.cli("estop", ROBOT, "--clear", "--key", str(rig.key_file))
    assert done.returncode == 0, done.stderr
    wait(lambda: rig.loop.estops == [True, False], "the signed clear")
    done = rig.cli(
        "goal", ROBOT, "--camera", "cam0", "--waypoints", "1,2", "3,4.5", "--yaw", "1.5",
        "--key", str(rig.key_file),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    goal = wait(lambda: rig.loop.goals, "the signed goal")[0]
    assert goal == {"camera": "cam0", "waypoints": [[1.0, 2.0], [3.0, 4.5]], "yaw": 1.5}
    assert rig.bus is not None and sum(rig.bus.rejected[ROBOT].values()) == 0


def test_a_replayed_clear_is_refused_also_after_a_restart(rig: Rig) -> None:
    frame = signed(rig, OperatorKind.CLEAR)
    rig.put("estop", frame)
    wait(lambda: rig.loop.estops == [False], "the signed clear")
    rig.put("estop", frame)
    wait(lambda: rig.rejected("replay") == 1, "the replay refused")
    # a refused clear is no verified clear: it latches
    wait(lambda: rig.loop.estops == [False, True], "the latch")
    rig.open_bus()  # a daemon restart on the same state folder
    assert (rig.state_dir / STATE_FILE).exists()
    rig.put("estop", frame)
    wait(lambda: rig.rejected("replay") == 1, "the replay refused after the restart")
    wait(lambda: rig.loop.estops == [False, True, True], "the latch")
    assert rig.counted("replay") == 2


def test_a_replayed_goal_is_refused_after_a_restart(rig: Rig) -> None:
    frame = OperatorSigner(rig.key, ROBOT).sign_goal({"camera": "cam0", "pose": [1, 2, None]})
    rig.put("goal", frame)
    wait(lambda: rig.loop.goals, "the goal")
    rig.open_bus()
    rig.put("goal", frame)
    wait(lambda: rig.rejected("replay") == 1, "the replayed goal refused")
    assert len(rig.loop.goals) == 1


def test_stale_and_early_signed_frames_are_refused(rig: Rig) -> None:
    rig.put("estop", signed(rig, OperatorKind.CLEAR, age_s=2 * MAX_SKEW_S))
    rig.put("goal", signed(rig, OperatorKind.GOAL, b"{}", age_s=-2 * MAX_SKEW_S))
    wait(lambda: rig.rejected("stale") == 2, "two stale frames refused")
    wait(lambda: rig.loop.estops == [True], "the latch")
    assert rig.loop.goals == []


def test_a_clear_signed_before_the_latest_estop_never_releases_it(rig: Rig) -> None:
    withheld = signed(rig, OperatorKind.CLEAR)
    time.sleep(0.01)
    rig.put("estop", b"stop")
    wait(lambda: rig.loop.estops == [True], "the e-stop")
    rig.put("estop", withheld)
    wait(lambda: rig.rejected(BEFORE_ESTOP) == 1, "the withheld clear refused")
    wait(lambda: rig.loop.estops == [True, True], "the latch")


def test_non_finite_goals_are_refused_with_a_reason(rig: Rig) -> None:
    rig.put("goal", signed(rig, OperatorKind.GOAL, b'{"camera": "c", "pose": [1, 2, NaN]}'))
    rig.put("goal", signed(rig, OperatorKind.GOAL, b'{"camera": "c", "pose": [1e999, 2, 0]}'))
    wait(lambda: rig.rejected("not_finite") == 2, "non-finite goals refused")
    assert rig.loop.goals == []


def test_a_big_payload_is_dropped_without_blocking_the_loop(rig: Rig) -> None:
    big = b"[" + b"0," * (BIG // 2) + b"0]"
    rig.loop.max_gap_s = 0.0
    for _ in range(3):
        rig.put("goal", big)
    rig.put("estop", big)
    wait(lambda: rig.rejected("too_large") == 3, "big goals refused")
    wait(lambda: rig.loop.estops == [True], "a big message on the e-stop key latches")
    assert rig.loop.goals == []
    assert rig.loop.max_gap_s < LOOP_GAP_S


def test_without_an_operator_key_goals_and_clears_are_refused(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    try:
        r.open_bus(with_key=False)
        r.put("goal", signed(r, OperatorKind.GOAL, b"{}"))
        r.put("estop", signed(r, OperatorKind.CLEAR))
        wait(lambda: r.rejected(NO_KEY) == 2, "both refused")
        wait(lambda: r.loop.estops == [True], "the latch")
        assert r.loop.goals == []
    finally:
        r.close()
