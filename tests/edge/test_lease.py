"""Which gateway commands a robot that several see: the arbiter's rule on its own (the
robot's lease, which makes sure at most one does, is tested in tests/drivers)."""

from __future__ import annotations

import pytest

from edge_runtime.config import LeaseConfig
from edge_runtime.lease import LeaseArbiter, LeaseFacts, LeaseRole, PeerView
from edge_runtime.peers import PeerViews

pytestmark = pytest.mark.gateway

ME, OTHER = 0x0A, 0x0B  # link sessions: ours, and the other gateway's


def arbiter() -> LeaseArbiter:
    return LeaseArbiter("r1", "gw-a", LeaseConfig(hysteresis=1.3, hold_ms=300))


def role(
    a: LeaseArbiter,
    own: float,
    peers: dict[str, PeerView],
    now: float,
    *,
    holds: bool = False,
    holder: int | None = 0,
) -> LeaseRole:
    """The arbiter's decision for gateway gw-a, whose link session is ME."""
    return a.decide(LeaseFacts(own, peers, holds=holds, holder=holder, session=ME, now=now))


def test_a_sole_gateway_drives_whatever_it_sees() -> None:
    a = arbiter()
    for own in (0.0, 500.0):
        assert role(a, own, {}, 1.0, holder=None) is LeaseRole.DRIVE


def test_the_better_view_claims_a_free_lease_and_ties_go_to_the_lower_id() -> None:
    a = arbiter()
    peers = {"gw-b": PeerView(800.0, 1.0)}
    assert role(a, 500.0, peers, 1.0) is LeaseRole.STANDBY
    assert role(a, 900.0, peers, 1.0) is LeaseRole.DRIVE
    tie = {"gw-b": PeerView(500.0, 1.0)}
    assert role(a, 500.0, tie, 1.0) is LeaseRole.DRIVE
    assert role(a, 0.0, {}, 1.0, holder=OTHER) is LeaseRole.STANDBY


def test_the_holder_releases_only_after_being_beaten_for_the_hold_time() -> None:
    a = arbiter()

    def step(own: float, peer: float, now: float) -> LeaseRole:
        peers = {"gw-b": PeerView(peer, now)}
        return role(a, own, peers, now, holds=True, holder=ME)

    assert step(500.0, 640.0, 0.0) is LeaseRole.DRIVE  # within the hysteresis
    assert step(500.0, 700.0, 0.1) is LeaseRole.DRIVE  # beaten, not for long
    assert step(500.0, 600.0, 0.2) is LeaseRole.DRIVE  # no longer beaten: the clock restarts
    assert step(500.0, 700.0, 0.3) is LeaseRole.DRIVE
    assert step(500.0, 700.0, 0.55) is LeaseRole.DRIVE
    assert step(500.0, 700.0, 0.61) is LeaseRole.RELEASE
    # having released, it does not claim back at once even where its view is as good
    peers = {"gw-b": PeerView(400.0, 0.7)}
    assert role(a, 500.0, peers, 0.7) is LeaseRole.STANDBY
    assert role(a, 500.0, peers, 0.95) is LeaseRole.DRIVE


def test_a_holder_that_lost_the_robot_hands_over_and_stale_views_count_for_nothing() -> None:
    a = arbiter()
    seen = {"gw-b": PeerView(300.0, 0.0)}
    assert role(a, 0.0, seen, 0.0, holds=True, holder=ME) is LeaseRole.DRIVE
    assert role(a, 0.0, seen, 0.31, holds=True, holder=ME) is LeaseRole.RELEASE
    stale = {"gw-b": PeerView(900.0, 0.0)}  # published 1 s ago: that gateway stopped seeing
    assert a.best_peer(stale, now=1.0) == (None, 0.0)
    assert role(a, 0.0, stale, 1.0, holds=True, holder=ME) is LeaseRole.DRIVE


def test_peer_views_ignore_our_own_bad_scores_and_gone_gateways() -> None:
    views = PeerViews("gw-a")
    views.put("r1", "gw-a", 900.0, 0.0)
    views.put("r1", "gw-b", float("nan"), 0.0)
    views.put("r1", "gw-c", 700.0, 0.0)
    assert views.of("r1") == {"gw-b": PeerView(0.0, 0.0), "gw-c": PeerView(700.0, 0.0)}
    views.drop("gw-c")
    assert set(views.of("r1")) == {"gw-b"}
