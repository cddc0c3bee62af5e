"""The daemon's zenoh bus over real zenoh on 127.0.0.1: only verified, fresh operator
messages release an e-stop, set a goal or reload the bundle; anything else on the e-stop key
latches.

Operators are other processes (`python -m nerfoot.cli estop/goal`, or a bare zenoh put),
so nothing is shared with the bus but the network. Findings 1, 5, 8 and 11 of issue 25.
The last tests fuzz the bus's zenoh handlers (through stub samples) and the JSON of goals,
10^4 cases each in CI; the deep run is in tests/drivers/test_fuzz.py.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from drivers import generate_key, write_key
from drivers.codec import Rejection
from drivers.operator import (
    MAX_SKEW_S,
    OperatorKind,
    OperatorSigner,
    encode_frame,
    parse_json,
)
from edge_runtime.bus import (
    BEFORE_ESTOP,
    GATEWAY,
    NO_KEY,
    STATE_FILE,
    EdgeBus,
    OperatorInbox,
    Reply,
)
from edge_runtime.config import ZenohConfig
from edge_runtime.metrics import EdgeMetrics
from edge_runtime.planner.goals import MAX_WAYPOINTS, Goal
from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.net import free_port
from tests.drivers.test_fuzz import mutate, mutations
from tests.fuzzing import FUZZ

pytestmark = pytest.mark.gateway

ROBOT = "r1"
RELOAD_KEY = "nerfoot/gateway/gateway/reload"  # zenoh.gateway_id's default
STATUS = {"gateway": "gateway", "ready": True, "robots": {ROBOT: {"robot": ROBOT}}}
"""what the test loop answers a status query with"""
BIG = 2_400_000  # bytes: the goal that blocked the loop for 0.3 s (finding 11)
LOOP_GAP_S = 0.1  # the longest loop pause allowed while big payloads arrive: a third of 0.3 s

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
        self.reloads = 0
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

    def on_reload(self, reply: Reply) -> None:
        """EdgeBus's reload callback: counted, answered as a daemon answers a swap."""
        self.reloads += 1
        reply({"result": "ok", "error": None, "bundle": {"sha256": "00" * 32}})

    def on_status(self, reply: Reply) -> None:
        """EdgeBus's status callback: answered with a status document of one robot."""
        reply(STATUS)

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
            on_reload=self.loop.on_reload,
            on_status=self.loop.on_status,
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

    def reload(self, key: Path) -> subprocess.CompletedProcess[str]:
        """`nerfoot edge reload --json` in a child process, signing with `key`."""
        cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "edge", "reload", "--key", str(key)]
        cmd += ["--connect", self.endpoint, "--timeout", "20", "--json"]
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
        # BLOCK: a 2.4 MB put fragments, and under DROP a busy 2-core machine loses
        # fragments; the bus's refusal is what is under test, not zenoh's delivery.
        pub = self._session.declare_publisher(
            f"nerfoot/{ROBOT}/{suffix}", congestion_control=zenoh.CongestionControl.BLOCK
        )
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


def test_signed_estop_clear_and_goal_from_the_cli_are_delivered(rig: Rig) -> None:
    done = rig.cli("estop", ROBOT, "--key", str(rig.key_file), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == {
        "key_expr": f"nerfoot/{ROBOT}/estop", "kind": "estop", "signed": True,
        "bytes": len(signed(rig, OperatorKind.ESTOP)), "matched": True,
    }  # fmt: skip
    wait(lambda: rig.loop.estops == [True], "the signed e-stop")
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


def test_a_signed_reload_from_the_cli_is_answered_and_a_foreign_one_rejected(
    rig: Rig, tmp_path: Path
) -> None:
    done = rig.reload(rig.key_file)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["result"] == "ok" and rig.loop.reloads == 1
    foreign = tmp_path / "foreign.key"
    write_key(foreign, generate_key())
    done = rig.reload(foreign)
    assert done.returncode == 1
    assert json.loads(done.stdout) == {"result": "rejected", "reason": "bad_tag", "detail": ""}
    assert rig.loop.reloads == 1
    assert rig.bus is not None and rig.bus.rejected[GATEWAY + "gateway"]["bad_tag"] == 1


def test_a_replayed_reload_is_rejected(rig: Rig) -> None:
    us = int(time.time() * 1e6)
    frame = encode_frame(
        rig.key, "gateway", OperatorKind.RELOAD, session=1, seq=us, t_us=us, payload=b""
    )
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", f'["{rig.endpoint}"]')
    with zenoh.open(conf) as session:
        time.sleep(0.3)  # let the session reach the bus
        answers = [
            [json.loads(r.ok.payload.to_bytes()) for r in session.get(RELOAD_KEY, payload=frame)]
            for _ in range(2)
        ]
    assert answers[0][0]["result"] == "ok"
    assert answers[1][0]["result"] == "rejected" and answers[1][0]["reason"] == "replay"
    assert rig.loop.reloads == 1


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


def test_without_an_operator_key_goals_clears_and_reloads_are_refused(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    try:
        r.open_bus(with_key=False)
        r.put("goal", signed(r, OperatorKind.GOAL, b"{}"))
        r.put("estop", signed(r, OperatorKind.CLEAR))
        wait(lambda: r.rejected(NO_KEY) == 2, "both refused")
        wait(lambda: r.loop.estops == [True], "the latch")
        assert r.loop.goals == []
        done = r.reload(r.key_file)
        assert done.returncode == 1 and json.loads(done.stdout)["reason"] == NO_KEY
        assert r.loop.reloads == 0
    finally:
        r.close()


@pytest.mark.parametrize(
    "message",
    [
        {"camera": "c", "waypoints": [[1.0, 2.0]], "yaw": math.nan},
        {"camera": "c", "waypoints": [[1.0, 2.0]], "yaw": math.inf},
        {"camera": "c", "pose": [1.0, math.nan, 0.0]},
        {"camera": "c", "waypoints": [[1.0, 2.0]] * (MAX_WAYPOINTS + 1)},
        "[" * 100_000,
    ],
    ids=["nan_yaw", "inf_yaw", "nan_pose", "too_many_waypoints", "deep"],
)
def test_bad_goal_messages_are_input_errors(message: Any) -> None:
    """Finding 8: a NaN yaw raised ValueError out of the goal handler."""
    with pytest.raises(InputError):
        Goal.from_json(message)


@pytest.mark.parametrize(
    "args",
    [
        ["goal", ROBOT, "--camera", "c", "--waypoints", "1,x", "--key", "KEY"],
        ["goal", ROBOT, "--camera", "c", "--waypoints", "1,2,3", "--key", "KEY"],
        ["goal", ROBOT, "--camera", "c", "--waypoints", "inf,2", "--key", "KEY"],
        ["goal", ROBOT, "--camera", "c", "--waypoints", "1,2", "--yaw", "nan", "--key", "KEY"],
        ["goal", ROBOT, "--camera", "c", "--waypoints", *["1,2"] * 257, "--key", "KEY"],
        ["goal", "r/1", "--camera", "c", "--waypoints", "1,2", "--key", "KEY"],
        ["goal", ROBOT, "--camera", "c", "--waypoints", "1,2", "--key", "missing.key"],
        ["goal", ROBOT, "--waypoints", "1,2", "--key", "KEY"],
        ["goal", ROBOT, "--frame", "site", "--camera", "c", "--waypoints", "1,2", "--key", "KEY"],
        ["estop", ROBOT, "--clear"],
        ["estop", "r 1"],
    ],
    ids=[
        "not_xy",
        "three",
        "inf",
        "nan_yaw",
        "too_many",
        "robot",
        "no_key_file",
        "no_camera",
        "site_and_camera",
        "clear",
        "id",
    ],
)
def test_operator_cli_refuses_bad_input_with_one_line(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:

    key_file = tmp_path / "operator.key"
    write_key(key_file, generate_key())
    argv = [str(key_file) if a == "KEY" else a for a in args]
    assert main([*argv, "--connect", "tcp/127.0.0.1:9", "--wait", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("nerfoot: error:") and "\n" not in err


# ---- fuzzing ----------------------------------------------------------------------------


@dataclass(frozen=True)
class StubPayload:
    """The part of zenoh.ZBytes the bus reads."""

    data: bytes

    def __len__(self) -> int:
        return len(self.data)

    def to_bytes(self) -> bytes:
        """The bytes."""
        return self.data


@dataclass(frozen=True)
class StubSample:
    """The part of zenoh.Sample the bus reads."""

    payload: StubPayload


@dataclass
class StubQuery:
    """The part of zenoh.Query the bus reads and answers."""

    payload: StubPayload | None
    key_expr: str = RELOAD_KEY
    answers: list[Any] = dataclasses.field(default_factory=list)
    dropped: bool = False

    def reply(self, key_expr: str, payload: str) -> None:
        """Keep the answer."""
        assert not self.dropped
        self.answers.append(json.loads(payload))

    def drop(self) -> None:
        """Finalise: no answer after this."""
        self.dropped = True


class StubLoop:
    """Keeps what the bus hands over until `run` (as a loop would, later, on its thread)."""

    def __init__(self) -> None:
        self.calls: list[tuple[Callable[..., None], tuple[Any, ...]]] = []

    def call_soon_threadsafe(self, fn: Callable[..., None], *args: Any) -> None:
        """Keep `fn(*args)` for `run`."""
        self.calls.append((fn, args))

    def run(self) -> None:
        """Run what was handed over, in order."""
        calls, self.calls = self.calls, []
        for fn, args in calls:
            fn(*args)


class Handlers:
    """An OperatorInbox with an operator key, what it delivered, and how often it refused."""

    def __init__(self, tmp_path: Path) -> None:
        self.key = generate_key()
        self.goals: list[Any] = []
        self.estops: list[bool] = []
        self.reloads: list[Reply] = []
        self.loop = StubLoop()
        self.inbox = OperatorInbox(
            [ROBOT],
            cast(asyncio.AbstractEventLoop, self.loop),
            lambda rid, obj: self.goals.append(obj),
            lambda rid, active: self.estops.append(active),
            on_reload=self.reloads.append,
            gateway_id="gateway",
            key=self.key,
            state_path=tmp_path / STATE_FILE,
        )
        self.goal = self.inbox.goal_callback(ROBOT)
        self.estop = self.inbox.estop_callback(ROBOT)
        self.reload = self.inbox.reload_callback()
        self.signer = OperatorSigner(self.key, ROBOT)
        self.gateway_signer = OperatorSigner(self.key, "gateway")

    def refused(self) -> int:
        """Refusals so far, all reasons."""
        return sum(self.inbox.rejected[ROBOT].values())

    def feed(self, cb: Callable[[Any], None], data: bytes) -> None:
        """One stub sample through a zenoh callback; wait for the worker, then run the loop."""
        cb(StubSample(StubPayload(data)))
        assert self.inbox.drain()
        self.loop.run()


@pytest.fixture
def handlers(tmp_path: Path) -> Iterator[Handlers]:
    """Bus handlers without a zenoh session."""
    h = Handlers(tmp_path)
    yield h
    h.inbox.close()


@pytest.mark.fuzz
def test_fuzz_goal_handler_delivers_no_unsigned_or_mutated_goal(handlers: Handlers) -> None:
    @FUZZ
    @given(st.binary(max_size=120), mutations, st.booleans())
    def run(data: bytes, m: tuple[int, int, int, bytes], mutated: bool) -> None:
        if mutated:
            data = mutate(handlers.signer.sign_goal({"camera": "c", "pose": [0, 0, 0]}), *m)
        before = handlers.refused()
        handlers.feed(handlers.goal, data)
        assert handlers.goals == [] and handlers.refused() == before + 1

    run()


@pytest.mark.fuzz
def test_fuzz_estop_handler_latches_on_everything_but_a_verified_clear(
    handlers: Handlers,
) -> None:
    @FUZZ
    @given(st.binary(max_size=120), mutations, st.booleans())
    def run(data: bytes, m: tuple[int, int, int, bytes], mutated: bool) -> None:
        if mutated:
            data = mutate(handlers.signer.sign(OperatorKind.CLEAR), *m)
        handlers.estops.clear()
        handlers.feed(handlers.estop, data)
        assert handlers.estops == [True]

    run()


@pytest.mark.fuzz
def test_fuzz_reload_handler_reloads_on_nothing_unsigned_or_mutated(handlers: Handlers) -> None:
    @FUZZ
    @given(st.binary(max_size=120), mutations, st.sampled_from(["gateway", ROBOT, None]))
    def run(data: bytes, m: tuple[int, int, int, bytes], signer: str | None) -> None:
        if signer is not None:  # a frame for this gateway mutated, or one for a robot
            frame = OperatorSigner(handlers.key, signer).sign(OperatorKind.RELOAD)
            data = mutate(frame, *m) if signer == "gateway" else frame
        query = StubQuery(StubPayload(data))
        handlers.reload(query)
        assert handlers.inbox.drain()
        handlers.loop.run()
        assert handlers.reloads == []
        assert query.dropped and [a["result"] for a in query.answers] == ["rejected"]

    run()
    query = StubQuery(StubPayload(handlers.gateway_signer.sign(OperatorKind.RELOAD)))
    handlers.reload(query)
    assert handlers.inbox.drain()
    handlers.loop.run()
    assert len(handlers.reloads) == 1 and query.answers == []  # the daemon answers it


def test_an_estop_flood_hands_the_loop_one_latch_and_a_later_clear_still_works(
    handlers: Handlers,
) -> None:
    for _ in range(1000):
        handlers.estop(StubSample(StubPayload(b"junk")))
    assert len(handlers.loop.calls) == 1  # the loop is not flooded
    handlers.loop.run()
    assert handlers.estops == [True]
    time.sleep(0.002)  # a clear signed after the e-stop
    handlers.feed(handlers.estop, handlers.signer.sign(OperatorKind.CLEAR))
    handlers.estop(StubSample(StubPayload(b"stop")))  # and an e-stop right after it
    handlers.loop.run()
    assert handlers.estops == [True, False, True]


goal_documents = st.fixed_dictionaries(
    {"camera": st.text(max_size=4)},
    optional={
        "waypoints": st.lists(st.tuples(st.floats(), st.floats()), max_size=4),
        "pose": st.tuples(st.floats(), st.floats(), st.none() | st.floats()),
        "yaw": st.none() | st.floats(),
        "tolerance_m": st.floats(),
        "yaw_tolerance_rad": st.floats(),
    },
).map(lambda m: json.dumps(m).encode())
JSON_TOKENS = [
    "[", "]", "{", "}", ",", ":", " ", '"a"', '"\\ud800"', "0", "-1", "2.5", "1e308", "1e999",
    "-1e999", "NaN", "Infinity", "-Infinity", "true", "null", "9" * 30, '"camera"', '"yaw"',
]  # fmt: skip


def _nested(inner: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner)


def json_text() -> st.SearchStrategy[bytes]:
    """Token soup near JSON (NaN, infinities, overflowing numbers, bad nesting), JSON
    documents of any shape, goal-shaped ones with any numbers, or plain junk: cheap to
    draw, so 10^4 fit in CI."""
    soup = st.lists(st.sampled_from(JSON_TOKENS), max_size=24).map(lambda t: "".join(t).encode())
    scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4)
    documents = st.recursive(scalars, _nested, max_leaves=5).map(lambda v: json.dumps(v).encode())
    return soup | documents | goal_documents | st.binary(max_size=32)


def finite(value: Any) -> bool:
    """Whether a parsed JSON value holds only finite numbers."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(finite(v) for v in value)
    if isinstance(value, dict):
        return all(finite(v) for v in value.values())
    return True


@pytest.mark.fuzz
@FUZZ
@given(json_text())
def test_fuzz_goal_json_is_finite_and_parses_or_is_refused(payload: bytes) -> None:
    """A goal's payload, as the bus then the planner read it: refused with a reason, or
    finite JSON that Goal.from_json turns into a finite goal or an InputError, nothing else
    (finding 8: a NaN yaw raised out of the handler)."""
    obj = parse_json(payload)
    if isinstance(obj, Rejection):
        return
    assert finite(obj)
    with contextlib.suppress(InputError):
        goal = Goal.from_json(obj)
        assert all(math.isfinite(c) for p in goal.waypoints for c in p)


def test_frames_from_the_operator_page_are_verified_as_from_zenoh(rig: Rig) -> None:
    bus = rig.open_bus()
    signer = OperatorSigner(rig.key, ROBOT)
    goal = {"camera": "cam0", "waypoints": [[1.0, 0.0]]}
    assert bus.inbox.submit(ROBOT, b"junk") is None
    assert bus.inbox.submit(ROBOT, signer.sign(OperatorKind.ESTOP)) is None  # a POST of its own
    assert bus.inbox.submit(ROBOT, signer.sign_goal(goal)) is OperatorKind.GOAL
    forged = OperatorSigner(generate_key(), ROBOT).sign(OperatorKind.CLEAR)
    assert bus.inbox.submit(ROBOT, forged) is OperatorKind.CLEAR
    assert bus.inbox.drain()
    wait(lambda: rig.loop.goals and rig.loop.estops, "the goal and the latch on the loop")
    assert rig.loop.goals == [goal]
    assert rig.loop.estops == [True]  # a refused clear latches, as on zenoh
    assert rig.rejected("bad_tag") == 1
