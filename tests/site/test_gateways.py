"""Two gateways, one robot: the gateway processes `gw1` (owning cam1) and `gw2` (cam2), the
world and the zenoh router as processes, the stand-in robot driven across the cameras'
shared floor and back. Judged from the receiver's applied setpoints: one session commands
at a time, the lease moves both ways, each handover leaves the robot at most 300 ms without
a valid command, no contact; a SIGKILL of the holder is answered by the robot's watchdog,
and the other gateway takes over once the lease has expired."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from nerfoot.site.gateways import (
    NEAR_CAM1,
    NEAR_CAM2,
    GatewaysOptions,
    GatewaysStack,
    drive_rounds,
    kill_holder,
)
from nerfoot.site.standin import write_standin

pytestmark = [pytest.mark.slow, pytest.mark.process]

LEASE_MS = 1000
WATCHDOG_MS = 300  # the robot config's default watchdog
DELIVERY_MS = 150  # the soak's bound on a stop's way to the wheels past the decision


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
    run = drive_rounds(stack, rounds=1)
    assert run["legs_reached"] == run["legs"] == 2
    holders = run["holders"]
    assert holders[0] == "gw1" and "gw2" in holders and holders[-1] == "gw1", holders
    assert max(run["handover_gaps_ms"]) <= 300.0, run
    assert run["collisions"] == 0
    # the gateways agreed: none sent a velocity command without the lease, and each
    # handover was a release then a claim (none waited for a lease to expire)
    receiver = run["receiver"]
    assert receiver["rejected"].get("not_holder", 0) == 0, receiver
    assert receiver["lease_releases"] >= 2 and receiver["lease_expiries"] == 0, receiver


def test_a_killed_holder_is_stopped_by_the_watchdog_and_the_other_takes_over(
    stack: GatewaysStack,
) -> None:
    run = kill_holder(stack)
    assert run["stop_reason"] == "watchdog" and run["stop_after_ms"] <= WATCHDOG_MS + DELIVERY_MS
    assert run["taken_by"] not in (None, run["killed"]), run
    # not before the lease expired: a lease_ms after the dead gateway's last valid frame,
    # which came up to a frame (100 ms at 10 fps) and its way before the kill
    assert run["taken_after_ms"] >= LEASE_MS - 350, run
