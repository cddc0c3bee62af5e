"""Operator frames (drivers/operator.py): each rejection reason, domain separation from
robot commands, the payload cap, non-finite JSON, and counters that survive a restart."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from drivers import Command, ConfigError, Kind, Role
from drivers.codec import BAD_TAG, MALFORMED, REPLAY, STALE, WRONG_ROBOT, Rejection
from drivers.freshness import Freshness
from drivers.operator import (
    MAX_FRAME,
    MAX_PAYLOAD,
    MAX_SKEW_S,
    NOT_FINITE,
    TOO_LARGE,
    OperatorCounters,
    OperatorKind,
    OperatorMessage,
    OperatorSigner,
    OperatorVerifier,
    encode_frame,
    parse_json,
    peek_kind,
)
from drivers.wire import WireCodec

pytestmark = pytest.mark.gateway

KEY = bytes(range(32))
ROBOT = "husky1"
GOALS = frozenset({OperatorKind.GOAL})
CLEARS = frozenset({OperatorKind.CLEAR})


def frame_at(wall: float, kind: OperatorKind = OperatorKind.CLEAR, payload: bytes = b"") -> bytes:
    """A frame whose counter and signing time are `wall` (s since the epoch)."""
    us = int(wall * 1e6)
    return encode_frame(KEY, ROBOT, kind, session=7, seq=us, t_us=us, payload=payload)


def test_signed_goal_round_trips() -> None:
    frame = OperatorSigner(KEY, ROBOT).sign_goal({"camera": "cam0", "waypoints": [[1.0, 2.0]]})
    got = OperatorVerifier(KEY, ROBOT).decode(frame, GOALS, 0, time.time())
    assert isinstance(got, OperatorMessage) and got.kind is OperatorKind.GOAL
    assert parse_json(got.payload) == {"camera": "cam0", "waypoints": [[1.0, 2.0]]}
    assert peek_kind(frame) is OperatorKind.GOAL


@pytest.mark.parametrize(
    ("make", "accept", "reason"),
    [
        (lambda now: b"clear", CLEARS, MALFORMED),
        (lambda now: b"", CLEARS, MALFORMED),
        (lambda now: frame_at(now, OperatorKind.GOAL), CLEARS, MALFORMED),
        (lambda now: frame_at(now)[:-1], CLEARS, MALFORMED),
        (lambda now: frame_at(now)[:-1] + b"\x00", CLEARS, BAD_TAG),
        (lambda now: b"\x00" * (MAX_FRAME + 1), CLEARS, TOO_LARGE),
        (lambda now: frame_at(now - 2 * MAX_SKEW_S), CLEARS, STALE),
        (lambda now: frame_at(now + 2 * MAX_SKEW_S), CLEARS, STALE),
    ],
    ids=["text", "empty", "kind", "short", "tag", "too_large", "old", "future"],
)
def test_rejections(
    make: Callable[[float], bytes], accept: frozenset[OperatorKind], reason: str
) -> None:
    # the frame is made when the test runs: one made at collection would drift into the
    # accepted window while earlier tests run
    now = time.time()
    got = OperatorVerifier(KEY, ROBOT).decode(make(now), accept, 0, now)
    assert isinstance(got, Rejection) and got.reason == reason


def test_a_payload_length_over_the_cap_is_refused_before_the_tag() -> None:
    frame = bytearray(frame_at(time.time()))
    frame[3 + len(ROBOT) + 20 : 3 + len(ROBOT) + 24] = (MAX_PAYLOAD + 1).to_bytes(4, "little")
    got = OperatorVerifier(KEY, ROBOT).decode(bytes(frame), CLEARS, 0, time.time())
    assert isinstance(got, Rejection) and got.reason == TOO_LARGE


def test_wrong_robot_and_replay() -> None:
    frame = frame_at(time.time())
    other = OperatorVerifier(KEY, "husky2").decode(frame, CLEARS, 0, time.time())
    assert isinstance(other, Rejection) and other.reason == WRONG_ROBOT
    ok = OperatorVerifier(KEY, ROBOT).decode(frame, CLEARS, 0, time.time())
    assert isinstance(ok, OperatorMessage)
    again = OperatorVerifier(KEY, ROBOT).decode(frame, CLEARS, ok.seq, time.time())
    assert isinstance(again, Rejection) and again.reason == REPLAY


def test_robot_commands_and_operator_messages_never_pass_as_each_other() -> None:
    """Even under one key: the domain strings differ, so tags never carry over."""
    wire = WireCodec(KEY, ROBOT, Role.ROBOT.accepts)
    (command,) = WireCodec(KEY, ROBOT, Role.GATEWAY.accepts).encode(
        Command(Kind.STOP, 0.0, 0.0, int(time.time() * 1e6), time.monotonic(), 200, 7)
    )
    as_operator = OperatorVerifier(KEY, ROBOT).decode(
        command, frozenset(OperatorKind), 0, time.time()
    )
    assert isinstance(as_operator, Rejection)
    for kind in OperatorKind:
        assert isinstance(wire.decode(frame_at(time.time(), kind), Freshness()), Rejection)


@pytest.mark.parametrize("text", ["NaN", "-Infinity", "[1e999]", '{"yaw": NaN}'])
def test_non_finite_json_is_refused_with_its_reason(text: str) -> None:
    got = parse_json(text.encode())
    assert isinstance(got, Rejection) and got.reason == NOT_FINITE


@pytest.mark.parametrize("payload", [b"[" * 50_000, b"\xff", b"{", b"1" * 5000])
def test_bad_json_is_malformed_and_never_raises(payload: bytes) -> None:
    got = parse_json(payload)
    assert isinstance(got, Rejection) and got.reason == MALFORMED


def test_sign_goal_refuses_nan_and_oversized_goals() -> None:
    signer = OperatorSigner(KEY, ROBOT)
    with pytest.raises(ValueError, match="goal cannot be sent"):
        signer.sign_goal({"yaw": float("nan")})
    with pytest.raises(ValueError, match="exceeds"):
        signer.sign_goal({"camera": "x" * MAX_PAYLOAD})


def test_counters_survive_a_restart(tmp_path: Path) -> None:
    path = tmp_path / "operator.json"
    OperatorCounters(path).commit(ROBOT, 42)
    restarted = OperatorCounters(path)
    assert restarted.last(ROBOT) == 42 and restarted.last("other") == 0
    restarted.commit(ROBOT, 41)  # never goes back
    assert OperatorCounters(path).last(ROBOT) == 42


def test_a_corrupt_counter_file_is_an_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "operator.json"
    path.write_text(json.dumps({"last_seq": {ROBOT: "soon"}}))
    with pytest.raises(ConfigError, match=r"operator\.json: last_seq"):
        OperatorCounters(path)
