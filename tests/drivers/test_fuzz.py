"""Property-based fuzzing of every decoder: random and mutated frames never raise and are
never accepted; only the untouched frame authenticates.

Wire, serial framing, CAN classic and FD and operator frames here; the bus's zenoh handlers
and the JSON of goals in tests/edge/test_bus.py. Each target runs 10^4
cases in CI (tests/fuzzing.py); the deep run, 10^5 each:

    NERFOOT_FUZZ=deep pytest -p no:cacheprovider tests/drivers/test_fuzz.py tests/edge/test_bus.py
"""

from __future__ import annotations

import time
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import Command, Kind, RobotState, RobotStatus, Role
from drivers.can.codec import CanCodec, CanFrame
from drivers.codec import Authentic, Rejection
from drivers.counter import SendCounter
from drivers.freshness import Freshness
from drivers.operator import (
    MAX_FRAME as OPERATOR_MAX_FRAME,
)
from drivers.operator import OperatorKind, OperatorMessage, OperatorSigner, OperatorVerifier
from drivers.serial.framing import MAX_ENCODED, Deframer, SerialCodec
from drivers.wire import MAX_FRAME, WireCodec
from tests.fuzzing import FUZZ, FUZZ_EXAMPLES

pytestmark = [pytest.mark.gateway, pytest.mark.fuzz]

KEY = bytes(range(32))
ROBOT = "husky1"
counter = SendCounter()


def command(kind: Kind = Kind.VELOCITY) -> Command:
    return Command(kind, 0.3, -0.2, counter.next(), time.monotonic(), 200, counter.session)


def synced() -> Freshness:
    """Freshness state of a receiver that has accepted this session's messages so far."""
    fresh = Freshness()
    verdict = fresh.check(counter.session, counter.next(), 200, time.monotonic())
    fresh.commit(verdict)
    return fresh


def wire_rx() -> WireCodec:
    return WireCodec(KEY, ROBOT, Role.ROBOT.accepts)


def mutate(data: bytes, where: int, xor: int, cut: int, extra: bytes) -> bytes:
    """One of: flip bits of a byte, cut the tail, append bytes (never the identity)."""
    if extra:
        return data + extra
    if cut:
        return data[: max(0, len(data) - cut)]
    i = where % len(data)
    return data[:i] + bytes([data[i] ^ xor]) + data[i + 1 :]


mutations = st.tuples(
    st.integers(0, 10**6), st.integers(1, 255), st.integers(0, 3), st.binary(max_size=3)
)


@FUZZ
@given(st.binary(max_size=MAX_FRAME + 20))
def test_wire_decoder_rejects_random_bytes(data: bytes) -> None:
    result = wire_rx().decode(data, Freshness())
    assert isinstance(result, Rejection)


@FUZZ
@given(mutations, st.sampled_from(list(Kind)[:4]))
def test_wire_decoder_rejects_mutated_frames(m: tuple[int, int, int, bytes], kind: Kind) -> None:
    codec = wire_rx()
    (frame,) = WireCodec(KEY, ROBOT, Role.GATEWAY.accepts).encode(command(kind))
    assert isinstance(codec.decode(frame, Freshness()), Authentic)
    assert isinstance(codec.decode(mutate(frame, *m), Freshness()), Rejection)


@FUZZ
@given(st.binary(max_size=MAX_ENCODED + 20))
def test_serial_decoder_rejects_random_bytes(data: bytes) -> None:
    result = SerialCodec(wire_rx()).decode(data.replace(b"\x00", b""), Freshness())
    assert result is None or isinstance(result, Rejection)


@FUZZ
@given(mutations)
def test_serial_decoder_rejects_mutated_frames(m: tuple[int, int, int, bytes]) -> None:
    tx = SerialCodec(WireCodec(KEY, ROBOT, Role.GATEWAY.accepts))
    (framed,) = tx.encode(command())
    unit = framed[:-1]
    mutated = mutate(unit, *m).replace(b"\x00", b"\x01")
    if mutated == unit:
        return
    result = SerialCodec(wire_rx()).decode(mutated, Freshness())
    assert result is None or isinstance(result, Rejection)


@FUZZ
@given(st.lists(st.binary(max_size=400), max_size=8))
def test_deframer_bounds_memory_and_resynchronises(chunks: list[bytes]) -> None:
    deframer = Deframer()
    for chunk in chunks:
        assert all(len(u) <= MAX_ENCODED + 1 for u in deframer.feed(chunk))
    (framed,) = SerialCodec(WireCodec(KEY, ROBOT, Role.GATEWAY.accepts)).encode(command())
    units = deframer.feed(b"\x00" + framed)
    assert isinstance(SerialCodec(wire_rx()).decode(units[-1], Freshness()), Authentic)


def can_rx() -> CanCodec:
    return CanCodec(KEY, ROBOT, "NERFOOT_STATUS", "NERFOOT_CMD", fd=False)


can_frames = st.lists(
    st.builds(
        CanFrame,
        st.sampled_from([0x120, 0x121, 0x122, 0x140, 0x130, 0x7FF]),
        st.binary(max_size=64),
        st.booleans(),
    ),
    max_size=6,
)


@FUZZ
@given(can_frames, st.booleans())
def test_can_decoder_rejects_random_frames(frames: list[CanFrame], is_synced: bool) -> None:
    codec, fresh = can_rx(), synced() if is_synced else Freshness()
    for unit in frames:
        result = codec.decode(unit, fresh)
        assert result is None or isinstance(result, Rejection)


@FUZZ
@given(st.integers(0, 2), mutations, st.booleans())
def test_can_decoder_rejects_mutated_messages(
    which: int, m: tuple[int, int, int, bytes], fd: bool
) -> None:
    tx = CanCodec(KEY, ROBOT, "NERFOOT_CMD", "NERFOOT_STATUS", fd=fd)
    frames = list(tx.encode(command(Kind.HEARTBEAT)))  # classic heartbeats carry a SYNC frame
    i = which % len(frames)
    frames[i] = replace(frames[i], data=mutate(frames[i].data, *m))
    codec, fresh = can_rx(), synced()
    results = [codec.decode(f, fresh) for f in frames]
    assert not any(isinstance(r, Authentic) for r in results)


@FUZZ
@given(st.booleans())
def test_can_status_round_trip(fd: bool) -> None:
    tx = CanCodec(KEY, ROBOT, "NERFOOT_STATUS", "NERFOOT_CMD", fd=fd)
    rx = CanCodec(KEY, ROBOT, "NERFOOT_CMD", "NERFOOT_STATUS", fd=fd)
    status = RobotStatus(RobotState.MOVING, 0.5, 0.25, 7, 3, counter.next(), 0.0, counter.session)
    results = [rx.decode(f, Freshness()) for f in tx.encode(status)]
    assert isinstance(results[-1], Authentic)
    got = results[-1].message
    assert isinstance(got, RobotStatus) and got.state is RobotState.MOVING and got.v == 0.5


@settings(FUZZ, max_examples=FUZZ_EXAMPLES // 10)  # not a decoder: 30 messages per case
@given(
    st.lists(
        st.tuples(st.integers(1, 3), st.integers(0, 50), st.floats(0, 0.5), st.integers(1, 300)),
        max_size=30,
    )
)
def test_freshness_accepts_only_increasing_counters_and_rejections_change_nothing(
    msgs: list[tuple[int, int, float, int]],
) -> None:
    """Whatever arrives, accepted counters strictly increase, and a rejected message leaves
    the state exactly as it was."""
    fresh, accepted, now = Freshness(), [], 100.0
    for session, seq, delay, validity in msgs:
        now += 0.01
        before = (fresh.last_seq, fresh.session, fresh._offset_s, fresh._offset_at)
        verdict = fresh.check(session, seq, validity, now + delay)
        if verdict.reason is None:
            fresh.commit(verdict)
            accepted.append(seq)
        else:
            assert (fresh.last_seq, fresh.session, fresh._offset_s, fresh._offset_at) == before
    assert accepted == sorted(set(accepted))


OPERATOR_KINDS = frozenset(OperatorKind)


# random heads, some padded to around the size cap (hypothesis draws big binaries slowly)
operator_junk = st.binary(max_size=200) | st.builds(
    lambda head, size: head + bytes(size),
    st.binary(max_size=64),
    st.integers(OPERATOR_MAX_FRAME - 80, OPERATOR_MAX_FRAME + 2),
)


@FUZZ
@given(operator_junk)
def test_operator_decoder_rejects_random_bytes(data: bytes) -> None:
    result = OperatorVerifier(KEY, ROBOT).decode(data, OPERATOR_KINDS, 0, time.time())
    assert isinstance(result, Rejection)


@FUZZ
@given(mutations, st.sampled_from(list(OperatorKind)), st.binary(max_size=40))
def test_operator_decoder_rejects_mutated_frames(
    m: tuple[int, int, int, bytes], kind: OperatorKind, payload: bytes
) -> None:
    verifier = OperatorVerifier(KEY, ROBOT)
    frame = OperatorSigner(KEY, ROBOT).sign(kind, payload)
    ok = verifier.decode(frame, OPERATOR_KINDS, 0, time.time())
    assert isinstance(ok, OperatorMessage) and ok.payload == payload and ok.kind is kind
    assert isinstance(verifier.decode(mutate(frame, *m), OPERATOR_KINDS, 0, time.time()), Rejection)
