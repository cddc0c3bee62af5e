"""Which gateway should command a robot that several see (docs/site.md, "Several gateways").

The robot's receiver holds the lease and lets exactly one gateway session move it
(docs/protocol.md, "Lease"); that is the safety. This is the liveness: each gateway
publishes how well it sees each robot (its view score: the controlling camera's mask
confidence times the footprint's pixels, the rule one gateway already uses between its own
cameras), and from its own score, its peers' and the robot's signed word on who holds the
lease, decides each moment:

- `DRIVE`: it holds the lease, or the lease is free and its view is the best: it commands
  the robot (its link claims the lease before the first velocity);
- `STANDBY`: another gateway holds the lease, or has the better view: it sends the robot
  nothing of its own but heartbeats (so its link stays acknowledged) and e-stops;
- `RELEASE`: it holds the lease and another's view has been `hysteresis` times better for
  `hold_ms`: it hands over with a signed release, then stands by.

A gateway with no peers in view drives as a sole gateway always did. The views are not
signed: a forged one can make a holder release (a stop, until the views agree again),
never make two gateways drive.

Pure on purpose (no I/O; the daemon passes what its link and its peers said), so it is
unit-tested alone.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from edge_runtime.config import LeaseConfig

log = logging.getLogger(__name__)


class LeaseRole(enum.StrEnum):
    """What a gateway does with one robot now."""

    DRIVE = "drive"
    STANDBY = "standby"
    RELEASE = "release"


@dataclass(frozen=True)
class LeaseFacts:
    """What a gateway knows of one robot's lease at one instant."""

    own: float
    """this gateway's view score (0: it cannot drive the robot)"""
    peers: Mapping[str, PeerView]
    """the other gateways' published views"""
    holds: bool
    """a recent signed status names this gateway's link as the holder"""
    holder: int | None
    """the holder that status names (0: none; None: unknown)"""
    session: int
    """this gateway's link session"""
    now: float


@dataclass(frozen=True)
class PeerView:
    """Another gateway's view score of a robot, and when (this gateway's monotonic s) it
    arrived."""

    score: float
    t: float


class LeaseArbiter:
    """Decides, for one robot, whether this gateway (`gateway`, its zenoh id) commands it."""

    def __init__(self, robot: str, gateway: str, config: LeaseConfig) -> None:
        self.robot = robot
        self.gateway = gateway
        self.config = config
        self.role = LeaseRole.DRIVE
        self._beaten_since: float | None = None
        self._released_t: float | None = None

    def best_peer(self, peers: Mapping[str, PeerView], now: float) -> tuple[str | None, float]:
        """The peer with the best fresh view, and its score ((None, 0) when none is fresh)."""
        timeout = self.config.view_timeout_ms / 1e3
        fresh = {g: p.score for g, p in peers.items() if g != self.gateway and now - p.t <= timeout}
        if not fresh:
            return None, 0.0
        best = max(sorted(fresh), key=lambda g: fresh[g])
        return best, fresh[best]

    def decide(self, facts: LeaseFacts) -> LeaseRole:
        """The role now, from `facts`."""
        role = self._decide(facts)
        if role is not self.role:
            log.info(
                "robot %s: lease role %s -> %s (own view %.0f)",
                self.robot,
                self.role,
                role,
                facts.own,
                extra={"robot": self.robot},
            )
        self.role = role
        return role

    def _decide(self, facts: LeaseFacts) -> LeaseRole:
        own, now, session, holder = facts.own, facts.now, facts.session, facts.holder
        peer, best = self.best_peer(facts.peers, now)
        hold_s = self.config.hold_ms / 1e3
        if facts.holds:
            if best > 0.0 and best > self.config.hysteresis * own:
                if self._beaten_since is None:
                    self._beaten_since = now
                if now - self._beaten_since >= hold_s:
                    self._beaten_since = None
                    self._released_t = now
                    return LeaseRole.RELEASE
            else:
                self._beaten_since = None
            return LeaseRole.DRIVE
        self._beaten_since = None
        if holder not in (None, 0, session):
            return LeaseRole.STANDBY  # the robot says another holds it
        if peer is None:
            return LeaseRole.DRIVE  # a sole gateway
        if self._released_t is not None and now - self._released_t < hold_s:
            return LeaseRole.STANDBY  # handed over moments ago: no claim back at once
        wins = own > best or (own == best and self.gateway < peer)
        return LeaseRole.DRIVE if own > 0.0 and wins else LeaseRole.STANDBY


class Leases:
    """A gateway's lease state, per robot: its arbiter, this gateway's latest view score of
    it, and when the robot status the motion check last took arrived (the daemon's)."""

    def __init__(self, robots: Iterable[str], gateway: str, config: LeaseConfig) -> None:
        self.arbiters = {rid: LeaseArbiter(rid, gateway, config) for rid in robots}
        self.next_publish = 0.0
        """when the views are published next (monotonic s)"""
        self.others_seen: dict[str, float] = {}
        """robot id -> arrival of the last robot status taken while another commanded"""
        self._views: dict[str, tuple[float, float]] = {}

    def saw(self, rid: str, score: float, now: float) -> None:
        """This gateway's view score of `rid` at `now` (0: it cannot drive it)."""
        self._views[rid] = (score, now)

    def view(self, rid: str, now: float, max_age_s: float) -> float:
        """This gateway's view score of `rid`: 0 when older than `max_age_s`."""
        score, seen_t = self._views.get(rid, (0.0, -math.inf))
        return score if now - seen_t <= max_age_s else 0.0
