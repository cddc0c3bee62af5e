"""Replay and staleness checks on the receiving side of a link (docs/protocol.md, "Freshness").

The sender's counter (`seq`) must strictly increase, and stay above `floor` (what a
receiver restored from its state file). A gateway starts its counter at its wall-clock time
in microseconds, so a restarted gateway continues above where the old one stopped and is
never locked out.

Because the counter is the sender's wall clock, `now - seq / 1e6` (receiver monotonic
minus sender wall clock) is one clock offset for every session of every sender that keeps
its wall clock. The receiver keeps the lowest such offset seen since it started (a minimum
filter allowed to drift 200 ppm): a message whose offset exceeds that minimum by more than
its validity window is stale. The minimum is shared across sessions, so a delay introduced
when a new gateway session starts is measured against the undelayed sessions before it.
`check` has no side effect; only `commit` changes state, after everything passed.

Where gateway and robot keep wall clocks in step (NTP/PTP), `max_skew_s` also refuses a
counter that far from the receiver's wall clock.

A robot that several gateways may command keeps the counter per session (`per_session`):
each gateway's counter is its own wall clock, so one gateway's frames would otherwise be
replays to a robot that had just accepted a frame of another whose clock is a millisecond
ahead, and a stop must never be refused for that. A session it has not seen must be above
the floor; the shared offset minimum still refuses one delayed past its validity window,
which bounds what replaying an unseen session's frames can do to what delivering them late
could. The last MAX_SESSIONS sessions are kept; one pushed out raises the floor to its
counter, so it cannot come back as unseen.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.codec import REPLAY, STALE

DRIFT = 200e-6  # clock drift allowed between sender and receiver, as a fraction of elapsed time
MAX_SESSIONS = 16
"""sessions whose counters a per-session end keeps: a site's gateways (a few per robot) and
their restarts of the last minutes"""


@dataclass(frozen=True)
class Verdict:
    """The outcome of `Freshness.check`: a rejection reason, or the state to commit."""

    reason: str | None
    age_s: float = 0.0
    session: int = 0
    seq: int = 0
    offset_s: float = 0.0
    now: float = 0.0


class Freshness:
    """The receiving end's view of its senders: the session, last counter and clock offset.

    `floor` is a counter nothing at or below may pass (restored after a restart). With
    `across_sessions` False the offset is learnt anew from each session's first message:
    for an end whose sender's wall clock need not be right (docs/protocol.md, "Delay bound").
    With `per_session` each session's counter only has to pass its own last value (and the
    floor). `last_seq` and `session` are always the most recently accepted message's.
    """

    def __init__(
        self,
        max_skew_s: float | None = None,
        floor: int = 0,
        *,
        across_sessions: bool = True,
        per_session: bool = False,
    ) -> None:
        self.max_skew_s = max_skew_s
        self.floor = floor
        self.across_sessions = across_sessions
        self.per_session = per_session
        self.last_seq: int | None = None
        self.session: int | None = None
        self._by_session: dict[int, int] = {}
        """session -> its last accepted counter, oldest first (per_session only)"""
        self._offset_s: float | None = None
        self._offset_at = 0.0

    def last_of(self, session: int) -> int | None:
        """The last accepted counter of `session` (per_session; otherwise the last of all)."""
        return self._by_session.get(session) if self.per_session else self.last_seq

    def check(
        self, session: int, seq: int, validity_ms: int, now: float, *, wall: float = 0.0
    ) -> Verdict:
        """Judge a message that has already passed authentication; changes nothing.

        `now` is the receiver's monotonic clock, `wall` its wall clock (used with max_skew_s).
        """
        if seq <= max(self.floor, self.last_of(session) or 0):
            return Verdict(REPLAY)
        if self.max_skew_s is not None and abs(seq / 1e6 - wall) > self.max_skew_s:
            return Verdict(STALE, age_s=wall - seq / 1e6)
        sample = now - seq / 1e6
        offset = sample
        if self._offset_s is not None and (self.across_sessions or session == self.session):
            offset = min(self._offset_s + DRIFT * (now - self._offset_at), sample)
        age = sample - offset
        if age * 1000.0 > validity_ms:
            return Verdict(STALE, age_s=age)
        return Verdict(None, age_s=age, session=session, seq=seq, offset_s=offset, now=now)

    def commit(self, verdict: Verdict) -> None:
        """Accept the message `verdict` was made for."""
        if verdict.reason is not None:
            raise ValueError(f"cannot commit a rejected message ({verdict.reason})")
        self.last_seq = verdict.seq
        self.session = verdict.session
        if self.per_session:
            self._by_session.pop(verdict.session, None)
            self._by_session[verdict.session] = verdict.seq
            if len(self._by_session) > MAX_SESSIONS:
                oldest = next(iter(self._by_session))
                self.floor = max(self.floor, self._by_session.pop(oldest))
        self._offset_s = verdict.offset_s
        self._offset_at = verdict.now
