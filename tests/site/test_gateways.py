"""Two gateways, one robot: the gateway processes `gw1` (owning cam1) and `gw2` (cam2), the
world and the zenoh router as processes, the stand-in robot driven across the cameras'
shared floor and back. Judged from the receiver's applied setpoints: one session commands
at a time, the lease moves both ways, each handover leaves the robot at most 300 ms without
a valid command, no contact; a SIGKILL of the holder is answered by the robot's watchdog,
and the other gateway takes over once the lease has expired."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

from nerfoot.site.gateways import GatewaysOptions, GatewaysStack, command_blocks, handover_gaps_s
from nerfoot.site.standin import write_standin

pytestmark = [pytest.mark.slow, pytest.mark.process]

NEAR_CAM1 = (1.0, -0.5, math.pi)
"""World pose on the floor both cameras see, 2.8 m from cam1 and 5.2 m from cam2: cam1's
view of the robot is the better by far"""
NEAR_CAM2 = (-1.5, -0.5, math.pi)
"""... and 3.0 m from cam2, 4.8 m from cam1: cam2's is the better by more than 1.3"""
LEASE_MS = 1000


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[GatewaysStack]:
    urdf, bundle = write_standin(tmp_path_factory.mktemp("standin"))
    options = GatewaysOptions(
        bundle=bundle.root,
        robot=str(urdf),
        gateways={"gw1": ["cam1"], "gw2": ["cam2"]},
        points_m=[NEAR_CAM1, NEAR_CAM2],
        lease_ms=LEASE_MS,
    )
    with GatewaysStack(options).running() as running:
        yield running


def test_the_lease_moves_both_ways_with_one_commander_at_a_time(stack: GatewaysStack) -> None:
    t0 = time.monotonic()
    stack.goal(1)
    assert stack.wait_at(1, timeout_s=60.0), "the robot never reached cam2's side"
    stack.goal(0)
    assert stack.wait_at(0, timeout_s=60.0), "the robot never came back"
    sessions = {s: g for g, s in stack.sessions().items()}
    blocks = command_blocks(stack.setpoints.since(t0))
    holders = [sessions.get(b.session, b.session) for b in blocks]
    assert holders[0] == "gw1" and "gw2" in holders and holders[-1] == "gw1", holders
    gaps = handover_gaps_s(blocks)
    assert max(gaps) <= 0.3, gaps
    truth = stack.truth()
    assert truth["collisions"] == 0
    # the gateways agreed: none sent a velocity command without the lease, and each
    # handover was a release then a claim (none waited for a lease to expire)
    receiver = truth["receiver"]
    assert receiver["rejected"].get("not_holder", 0) == 0, receiver
    assert receiver["lease_releases"] >= 2 and receiver["lease_expiries"] == 0, receiver


def test_a_killed_holder_is_stopped_by_the_watchdog_and_the_other_takes_over(
    stack: GatewaysStack,
) -> None:
    stack.goal(1)
    end = time.monotonic() + 30.0
    blocks = command_blocks(stack.setpoints.since(time.monotonic() - 0.5))
    while not blocks and time.monotonic() < end:
        time.sleep(0.05)
        blocks = command_blocks(stack.setpoints.since(time.monotonic() - 0.5))
    assert blocks, "nobody drove towards the goal"
    sessions = {s: g for g, s in stack.sessions().items()}
    holder = sessions[blocks[-1].session]
    killed = stack.kill(holder)
    time.sleep(LEASE_MS / 1e3 + 4.0)
    after = stack.setpoints.since(killed)
    stop = next(r for r in after if r[1] == 0.0 and r[2] == 0.0)
    assert stop[3] == "watchdog" and stop[0] - killed <= 0.3 + 0.15
    taken = command_blocks(after)
    assert taken and taken[0].session != blocks[-1].session, "nobody took over"
    assert taken[0].first_t - killed >= LEASE_MS / 1e3 - 0.35  # not before the lease expired
