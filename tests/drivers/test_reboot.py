"""A receiver forgets nothing across a crash: `nerfoot robot listen --state F` processes,
killed with SIGKILL and restarted, over zenoh on 127.0.0.1, reject every frame recorded
before the kill and stay e-stopped; a corrupt state file refuses to start; a counter locked
ahead by a fast gateway clock is recovered with `nerfoot robot state --forget-counter`."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from drivers import Command, Kind, Receiver, RobotStatus, Role, Setpoint, load_key, open_link
from drivers import receiver as receiver_module
from drivers.counter import SendCounter
from drivers.freshness import Freshness
from drivers.receiver import PERSIST_PERIOD_US
from drivers.receiver_state import ReceiverState, load_receiver_state, save_receiver_state
from drivers.wire import WireCodec
from drivers.zenoh.transport import ZenohTransport
from tests.drivers.conftest import ROBOT, Listener, free_port, wait_for
from tests.drivers.test_cli import nerfoot

pytestmark = pytest.mark.gateway

DAY_US = 86_400 * 10**6


@dataclass
class Gateway:
    """A raw gateway on zenoh that listens on `port`: signs what it is told, keeps every
    frame it sent (what an eavesdropper records) and decodes the robot's status."""

    key: bytes
    port: int
    statuses: list[RobotStatus] = field(default_factory=list)
    sent: list[bytes] = field(default_factory=list)
    last_seq: int = 0

    def __post_init__(self) -> None:
        self.counter = SendCounter()
        self._codec = WireCodec(self.key, ROBOT, Role.ROBOT.accepts)
        self._status_codec = WireCodec(self.key, ROBOT, frozenset({Kind.STATUS}))
        self.transport = ZenohTransport(
            ROBOT, Role.GATEWAY, {"listen": [f"tcp/127.0.0.1:{self.port}"]}
        )
        self.transport.open(self._on_status)

    def _on_status(self, unit: bytes) -> None:
        decoded = self._status_codec.decode(unit, Freshness())
        if decoded is not None and isinstance(decoded.message, RobotStatus):
            self.statuses.append(decoded.message)

    def send(self, kind: Kind = Kind.VELOCITY, v: float = 0.0, validity_ms: int = 1000) -> None:
        """Sign and put one fresh command; a velocity command after a claim, as a link does."""
        if kind is Kind.VELOCITY:
            self.send(Kind.CLAIM, validity_ms=validity_ms)
        command = Command(
            kind, v, 0.0, self.counter.next(), time.monotonic(), validity_ms, self.counter.session
        )
        frame = self._codec.encode(command)[0]
        self.last_seq = command.seq
        self.sent.append(frame)
        self.transport.write([frame])

    def replay(self, frames: list[bytes]) -> None:
        """Put frames exactly as recorded: no key needed."""
        self.transport.write(frames)

    def junk(self) -> None:
        """A frame with a broken tag (proves the robot listens: it rejects it as bad_tag)."""
        frame = self._codec.encode(
            Command(Kind.VELOCITY, 0.9, 0.0, 1, 0.0, 200, self.counter.session)
        )[0]
        self.transport.write([frame[:-1] + bytes([frame[-1] ^ 1])])


@contextmanager
def gateway(key: bytes) -> Iterator[Gateway]:
    """A Gateway on a free loopback port, closed afterwards."""
    gw = Gateway(key, free_port())
    try:
        yield gw
    finally:
        gw.transport.close()


def robot(
    listener: Callable[[list[str]], Listener], key_file: Path, state: Path, port: int
) -> Listener:
    """`nerfoot robot listen --state` connecting to the gateway's port."""
    return listener(
        [
            *("--transport", "zenoh", "--robot", ROBOT, "--key", str(key_file)),
            *("--state", str(state), "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "0.5"),
        ]
    )


def commands(proc: Listener) -> list[dict[str, Any]]:
    return [s for s in proc.setpoints() if s["reason"] == "command"]


def kill(proc: Listener) -> None:
    proc.proc.kill()  # SIGKILL: no final write, no clean close
    proc.proc.wait(10)


def send_until(
    send: Callable[[], object], done: Callable[[], bool], timeout: float, what: str
) -> None:
    """Send (every 50 ms) until `done` holds: the robot's process may not be listening yet."""

    def step() -> bool:
        send()
        time.sleep(0.05)
        return done()

    wait_for(step, timeout, what)


def until_listening(gw: Gateway, proc: Listener) -> None:
    """Send junk until the robot rejects it: it is subscribed."""

    send_until(
        gw.junk,
        lambda: "bad_tag" in proc.rejections(),
        30,
        "the restarted robot to listen",
    )


def test_recorded_frames_are_not_replayed_after_a_kill(
    listener: Callable[[list[str]], Listener], key_file: Path, tmp_path: Path
) -> None:
    state = tmp_path / "rx.json"
    with gateway(load_key(key_file)) as gw:
        first = robot(listener, key_file, state, gw.port)

        send_until(lambda: gw.send(v=0.1), lambda: bool(commands(first)), 30, "the robot to drive")
        for _ in range(30):
            gw.send(v=0.2)
            time.sleep(0.02)
        wait_for(lambda: len(commands(first)) >= 31, 10, "the 30 commands")
        recorded = list(gw.sent)
        kill(first)

        second = robot(listener, key_file, state, gw.port)
        until_listening(gw, second)
        gw.replay(recorded)
        wait_for(lambda: second.rejections().count("replay") == len(recorded), 10, "replays")
        assert commands(second) == []

        send_until(
            lambda: gw.send(v=0.3),
            lambda: bool(commands(second)),
            10,
            "a live command after the restart",
        )  # a live gateway is past the restored floor within 2 s


def test_an_estopped_robot_is_still_estopped_after_a_kill(
    listener: Callable[[list[str]], Listener], key_file: Path, tmp_path: Path
) -> None:
    state = tmp_path / "rx.json"
    with gateway(load_key(key_file)) as gw:
        first = robot(listener, key_file, state, gw.port)

        send_until(
            lambda: gw.send(Kind.ESTOP),
            lambda: any(s["reason"] == "estop" for s in first.setpoints()),
            30,
            "the e-stop",
        )
        kill(first)
        before = {s.session for s in gw.statuses}
        second = robot(listener, key_file, state, gw.port)
        until_listening(gw, second)

        def news() -> list[RobotStatus]:
            return [s for s in gw.statuses if s.session not in before]

        send_until(
            lambda: gw.send(v=0.4),
            lambda: bool(news()) and news()[-1].last_seq == gw.last_seq,
            10,
            "the restarted robot to accept (and ignore) commands",
        )
        assert {s.state.name for s in news()} == {"ESTOPPED"}
        assert commands(second) == []
        gw.send(Kind.STOP)  # a stop does not release it either
        gw.send(Kind.RESET)
        wait_for(lambda: any(s["reason"] == "reset" for s in second.setpoints()), 5, "reset")
        gw.send(v=0.4)
        wait_for(lambda: commands(second), 5, "a command after the reset")


@pytest.mark.parametrize(
    ("content", "field_name"),
    [
        ("{not json", "not JSON"),
        ('{"format": 1, "robot": "husky1", "last_seq": -1, "estopped": false}', "last_seq"),
        ('{"format": 1, "robot": "other", "last_seq": null, "estopped": false}', "robot"),
        ('{"format": 1, "robot": "husky1", "last_seq": null, "estopped": "no"}', "estopped"),
    ],
)
def test_a_corrupt_state_file_refuses_to_start(
    key_file: Path, tmp_path: Path, content: str, field_name: str
) -> None:
    state = tmp_path / "rx.json"
    state.write_text(content)
    done = nerfoot(
        *("robot", "listen", "--transport", "can", "--robot", ROBOT),
        *("--key", str(key_file), "--state", str(state), "--duration", "1"),
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and str(state) in done.stderr
    assert field_name in done.stderr


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc")
def test_a_state_file_that_cannot_be_written_refuses_to_start(key_file: Path) -> None:
    """Found at start, not at the first command (which would then never be acted on); /proc
    reads as a folder without the file and takes no new file, even from root."""
    state = Path("/proc/nerfoot-receiver.json")
    done = nerfoot(
        *("robot", "listen", "--transport", "can", "--robot", ROBOT),
        *("--key", str(key_file), "--state", str(state), "--duration", "1"),
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and f"{state}: cannot write state file" in done.stderr


def test_forget_counter_recovers_a_lockout_and_keeps_the_latch(
    key: bytes, key_file: Path, tmp_path: Path
) -> None:
    """Finding 7 on the robot: a gateway clock 30 days fast left a counter no corrected
    gateway can pass; `nerfoot robot state --forget-counter` clears it, the latch stays."""
    state = tmp_path / "rx.json"
    ahead = time.time_ns() // 1000 + 30 * DAY_US
    save_receiver_state(state, ROBOT, ReceiverState(ahead, estopped=True))

    def stop_once(channel: str) -> Receiver:
        rx = Receiver("can", ROBOT, key, options={"channel": channel}, state_path=state)
        with rx, open_link("can", ROBOT, key, options={"channel": channel}) as link:
            link.send_stop()
            wait_for(lambda: rx.stats.accepted or rx.stats.rejected["replay"], 5, "the stop")
        return rx

    locked = stop_once("lockout1")
    assert locked.stats.rejected["replay"] == 1 and locked.stats.accepted == 0
    done = nerfoot(
        *("robot", "state", "--robot", ROBOT, "--state", str(state), "--forget-counter"),
        "--json",
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == {"state": str(state), "last_seq": None, "estopped": True}
    assert load_receiver_state(state, ROBOT) == ReceiverState(None, estopped=True)
    rx = stop_once("lockout2")
    assert rx.stats.accepted == 1 and rx.estopped  # accepted again, and still latched
    assert load_receiver_state(state, ROBOT).estopped


def test_state_defaults_to_the_state_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NERFOOT_STATE_DIR", str(tmp_path))
    done = nerfoot("robot", "state", "--robot", ROBOT, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["state"] == str(tmp_path / f"receiver-{ROBOT}.json")


def test_the_counter_is_stored_before_it_is_acted_on_and_about_once_a_second(
    key: bytes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Whenever a command is applied, the file already holds a counter at most one persist
    period below it; and that costs about one write a second, not one per command."""
    state = tmp_path / "rx.json"
    writes: list[int | None] = []
    store = receiver_module.save_receiver_state

    def counting(path: Path, robot_id: str, value: ReceiverState) -> None:
        writes.append(value.last_seq)
        store(path, robot_id, value)

    monkeypatch.setattr(receiver_module, "save_receiver_state", counting)
    lag_us: list[int] = []

    def output(setpoint: Setpoint) -> None:
        if setpoint.reason == "command":
            stored = load_receiver_state(state, ROBOT).last_seq
            lag_us.append(setpoint.seq - (stored or 0))

    options = {"channel": "persist"}
    with (
        Receiver("can", ROBOT, key, options=options, state_path=state, output=output),
        open_link("can", ROBOT, key, options=options) as link,
    ):
        for _ in range(50):  # 50 commands over 1.5 s
            link.send_velocity(0.1, 0.0, validity_ms=1000)
            time.sleep(0.03)
        wait_for(lambda: len(lag_us) == 50, 5, "the commands")
    assert all(0 <= lag <= PERSIST_PERIOD_US for lag in lag_us)
    assert writes[0] is None and 2 <= len(writes[1:]) <= 3  # start, then ~1 a second


def test_a_failing_state_disk_blocks_motion_never_a_stop(
    key: bytes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Motion waits for its counter to be stored, so a disk fault refuses it (and stops the
    robot); an e-stop acts first and latches in memory, and its write is retried."""
    state = tmp_path / "rx.json"
    disk_ok = [True]
    store = receiver_module.save_receiver_state

    def flaky(path: Path, robot_id: str, value: ReceiverState) -> None:
        if not disk_ok[0]:
            raise OSError(5, "Input/output error")
        store(path, robot_id, value)

    monkeypatch.setattr(receiver_module, "save_receiver_state", flaky)
    options = {"channel": "flaky-disk"}
    applied: list[Setpoint] = []
    with (
        Receiver("can", ROBOT, key, options=options, state_path=state, output=applied.append) as rx,
        open_link("can", ROBOT, key, options=options) as link,
    ):
        disk_ok[0] = False
        link.send_velocity(0.3, 0.0)
        wait_for(lambda: rx.stats.rejected["internal"] == 2, 5, "the refused command")
        # the link's claim moves nothing, so it acts before its counter's write fails; the
        # velocity command after it is refused before it acts
        assert applied == [] and rx.stats.accepted == 1
        link.send_estop()
        wait_for(lambda: applied, 5, "the e-stop")
        assert applied[0].reason == "estop" and rx.estopped
        assert not load_receiver_state(state, ROBOT).estopped  # not stored yet
        disk_ok[0] = True
        wait_for(lambda: load_receiver_state(state, ROBOT).estopped, 5, "the retried write")
