"""The receiver's worker cannot die and junk cannot crowd it out: counters saturate where
they are encoded, an exception in the output or the tick leaves the robot stopped and the
worker running, and a junk flood is dropped and counted, never ahead of an authentic frame."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from drivers import Setpoint, open_link
from drivers.inbox import JUNK_ROOM, Inbox
from drivers.wire import U32_MAX
from tests.drivers.conftest import ROBOT, wait_for
from tests.drivers.rigs import flip_last, rig
from tests.drivers.test_link import pair

pytestmark = pytest.mark.gateway


def test_rejected_count_past_u32_saturates_and_the_worker_lives(key: bytes, tmp_path: Path) -> None:
    """Finding 2: the u32 status field raised struct.error past 2^32 and killed the worker."""
    with pair("zenoh", key, tmp_path) as (rx, applied, opts, _):
        rx.stats.rejected["bad_tag"] = 2**32 + 7
        with open_link("zenoh", ROBOT, key, options=opts) as link:
            wait_for(lambda: link.status is not None, 10, "a status")
            assert link.status is not None and link.status.rejected == U32_MAX
            link.send_velocity(0.2, 0.0)
            wait_for(lambda: [s.reason for s in applied] == ["command", "watchdog"], 5, "a stop")
        assert rx._thread.is_alive()


def test_an_output_that_raises_leaves_the_robot_stopped(key: bytes, tmp_path: Path) -> None:
    """The failed setpoint is followed at once by a stop, not only when the watchdog expires."""

    def motor_fault(setpoint: Setpoint) -> None:
        if setpoint.v:
            raise RuntimeError("motor controller fault")

    with rig("can", key, tmp_path, timeout_s=1.0, on_setpoint=motor_fault) as r:
        for n in (2, 4):
            r.send(r.encode(r.command(0.3, validity_ms=1000)))
            wait_for(lambda n=n: len(r.setpoints) >= n, 5, "the stop after the fault")
            assert r.setpoints[n - 1].v == 0.0
            assert r.setpoints[n - 1].t - r.setpoints[n - 2].t < 0.1
        assert r.receiver.setpoint.v == 0.0 and r.receiver._thread.is_alive()
        assert r.receiver.stats.rejected["internal"] == 2


def test_an_exception_in_the_tick_stops_the_robot_and_the_worker_goes_on(
    key: bytes, tmp_path: Path
) -> None:
    """The tick (watchdog, status) ran outside the guarded loop: one exception ended it."""
    with (
        pair("can", key, tmp_path, timeout_s=1.0) as (rx, applied, opts, _),
        open_link("can", ROBOT, key, options=opts) as link,
    ):

        def broken(*_: Any) -> Any:
            raise RuntimeError("status encoder bug")

        rx._codec.encode = broken  # type: ignore[method-assign]
        for n in (2, 4):
            link.send_velocity(0.3, 0.0, validity_ms=1000)
            wait_for(lambda n=n: len(applied) >= n, 5, "the stop after the failing tick")
            assert applied[n - 2].reason == "command" and applied[n - 1].v == 0.0
            assert applied[n - 1].t - applied[n - 2].t < 0.2
        assert rx.stats.failures >= 2 and rx._thread.is_alive()


def test_a_junk_flood_is_dropped_and_never_ahead_of_a_command(key: bytes, tmp_path: Path) -> None:
    """While the worker is stalled, junk fills only its own bounded room (the rest is dropped
    and counted); the authentic command that came after it is handled first."""
    gate, junk_seen = threading.Event(), []
    flood = 4 * JUNK_ROOM
    rejected_so_far: list[Callable[[], int]] = []

    def stall_then_count(setpoint: Setpoint) -> None:
        if setpoint.seq == first_seq:
            gate.wait(10)  # the worker stalls inside the first command
        elif setpoint.reason == "command":
            junk_seen.append(rejected_so_far[0]())

    with rig("can", key, tmp_path, timeout_s=2.0, on_setpoint=stall_then_count) as r:
        rejected_so_far.append(lambda: len(r.rejected))
        first = r.command(0.1, validity_ms=1000)
        first_seq = first.seq
        r.send(r.encode(first))
        wait_for(lambda: r.setpoints, 5, "the first command")
        for _ in range(flood):
            junk = r.encode(r.command(0.9))
            junk[-1] = flip_last(junk[-1])
            r.send(junk)
        r.send(r.encode(r.command(0.5, validity_ms=1000)))
        time.sleep(0.5)  # the transport thread authenticates the flood meanwhile
        gate.set()
        wait_for(lambda: junk_seen, 10, "the second command")
        assert junk_seen == [0]  # before it, FIFO order put every junk message
        wait_for(lambda: len(r.rejected) == JUNK_ROOM, 10, "the junk kept")
        assert [round(s.v, 3) for s in r.setpoints if s.reason == "command"] == [0.1, 0.5]
        assert r.receiver._inbox.dropped_junk == flood - JUNK_ROOM
        wait_for(lambda: r.receiver.stats.dropped_junk == flood - JUNK_ROOM, 5, "the count")


def test_a_full_authentic_room_drops_its_oldest_frame() -> None:
    """Only a stalled worker fills it; a newer command supersedes an older one."""
    inbox: Inbox[int, str] = Inbox(authentic_room=2, junk_room=1)
    for item in (1, 2, 3):
        inbox.put_authentic(item)
    inbox.put_junk("a")
    inbox.put_junk("b")
    assert [inbox.get(0.0) for _ in range(4)] == [2, 3, "a", None]
    assert (inbox.dropped_authentic, inbox.dropped_junk) == (1, 1)
