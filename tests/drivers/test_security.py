"""Forged, replayed, reordered, misaddressed, truncated, oversized and expired messages are
rejected and counted on every transport; nothing rejected changes the receiver's state."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from drivers import Command, Kind
from drivers.can.codec import CanFrame
from drivers.counter import SendCounter
from drivers.serial.framing import frame
from tests.drivers.conftest import wait_for
from tests.drivers.rigs import Rig, flip_last, rig

pytestmark = pytest.mark.gateway

TRANSPORTS = ["zenoh", "serial", "can"]


def send(r: Rig, units: list[object], *, framed: bool = False) -> str:
    before = r.counts()
    r.send(units, framed=framed)
    return r.outcome(before)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_attacks_are_rejected_and_counted(transport: str, key: bytes, tmp_path: Path) -> None:
    with rig(transport, key, tmp_path) as r:
        first = r.encode(r.command(0.2, 0.1))
        assert send(r, first) == "command"
        assert r.setpoints[-1].v == pytest.approx(0.2, abs=1e-3)

        forged = r.encode(r.command(0.9))
        forged[-1] = flip_last(forged[-1])
        assert send(r, forged) == "bad_tag"

        assert send(r, first) == "replay"

        b, c = r.encode(r.command(0.3)), r.encode(r.command(0.4))
        assert send(r, c) == "command"
        # on classic CAN the counter's high bits are rebuilt from the last one accepted, so an
        # older message without its SYNC frame fails the tag instead: rejected either way
        assert send(r, b) in ({"replay", "bad_tag"} if transport == "can" else {"replay"})

        other = r.encode(r.command(0.5), robot_id="intruder")
        assert send(r, other) == ("bad_tag" if transport == "can" else "wrong_robot")

        valid = r.encode(r.command(0.6))
        if transport == "can":
            truncated = [*valid[:-1], CanFrame(valid[-1].arbitration_id, valid[-1].data[:7])]
            oversized = [CanFrame(0x140, bytes(64), fd=True)]
        else:
            truncated = [valid[0][:-1]]
            oversized = [valid[0] + b"\x01"]
        assert send(r, truncated) == "malformed"
        assert send(r, oversized) == "malformed"

        late = r.encode(r.command(0.7, validity_ms=100))
        time.sleep(0.2)
        assert send(r, late) == "stale"

        assert send(r, r.encode(r.command(0.8))) == "command"
        stats = r.receiver.stats.rejected
        assert stats["bad_tag"] >= 1 and stats["malformed"] == 2 and stats["stale"] == 1
        assert sum(stats.values()) == len(r.rejected) == 7
        assert [round(s.v, 3) for s in r.setpoints if s.reason == "command"] == [0.2, 0.4, 0.8]


@pytest.mark.parametrize("transport", ["zenoh", "can"])
def test_rejected_message_changes_no_state(transport: str, key: bytes, tmp_path: Path) -> None:
    """A forged message with a far-future counter must not lock out the real gateway."""
    with rig(transport, key, tmp_path) as r:
        assert send(r, r.encode(r.command(0.1))) == "command"
        future = r.command(0.9)
        future = type(future)(
            future.kind, 0.9, 0.0, future.seq + 10**12, future.t, 200, future.session
        )
        forged = r.encode(future)
        forged[-1] = flip_last(forged[-1])
        assert send(r, forged) == "bad_tag"
        assert send(r, r.encode(r.command(0.3))) == "command"
        assert r.receiver.setpoint.v == pytest.approx(0.3, abs=1e-3)


def test_serial_resynchronises_after_garbage(key: bytes, tmp_path: Path) -> None:
    with rig("serial", key, tmp_path) as r:
        wire = r.encode(r.command(0.2))[0]
        noisy = frame(wire)
        noisy = noisy[:5] + bytes([noisy[5] ^ 0x40]) + noisy[6:]
        assert send(r, [noisy], framed=True) in {"bad_crc", "malformed"}
        # garbage with no delimiter, longer than any frame, then a valid frame
        before = r.counts()
        r.raw.write([bytes(range(1, 256)) * 3 + b"\x00" + frame(r.encode(r.command(0.4))[0])])
        wait_for(lambda: len(r.setpoints) > before[0], 5, "a setpoint")
        assert r.setpoints[-1].v == pytest.approx(0.4, abs=1e-3)
        assert "malformed" in [x.reason for x in r.rejected]


@pytest.mark.parametrize("transport", ["zenoh", "can"])
def test_a_delay_from_the_start_of_a_new_session_is_stale(
    transport: str, key: bytes, tmp_path: Path
) -> None:
    """Finding 6: the clock offset was learnt from each session's first frame, so a link that
    delayed a new gateway session from its start went unseen. The lowest offset seen across
    sessions (the counter is the sender's wall clock) exposes it; a normal restart passes."""
    delay_s = 0.5
    with rig(transport, key, tmp_path) as r:
        assert send(r, r.encode(r.command(0.1))) == "command"
        time.sleep(delay_s + 0.1)  # the first gateway is gone; a new one starts, delayed
        delayed = SendCounter()
        outcomes = []
        for _ in range(10):
            r._can_codecs.clear()  # CAN: a SYNC frame with each, it names the new session
            seq = delayed.next() - round(delay_s * 1e6)
            late = Command(
                Kind.VELOCITY, 0.2, 0.0, seq, time.monotonic() - delay_s, 200, delayed.session
            )
            outcomes.append(send(r, r.encode(late)))
        assert outcomes == ["stale"] * 10
        r.counter = SendCounter()  # a gateway restarted normally
        r._can_codecs.clear()
        r.claim()  # once the old session's lease has expired
        assert send(r, r.encode(r.command(0.3))) == "command"
