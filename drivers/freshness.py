"""Replay and staleness checks on the receiving side of a link (docs/protocol.md, "Freshness").

The sender's counter (`seq`) must strictly increase. A gateway starts its counter at its
wall-clock time in microseconds, so a restarted gateway continues above where the old one
stopped and is never locked out. The sender's timestamp is on its own monotonic clock;
the receiver learns the clock offset from the least-delayed message of the sender's session
(a min filter that may drift 200 ppm), and a message whose delay exceeds its validity window
is stale. `check` has no side effect; only `commit` changes state, after everything passed.

A receiver that has just started knows no counter yet, so it would take a recorded message
as the start of a session. Where gateway and robot keep wall clocks in step (NTP/PTP), a
`max_skew_s` closes that gap: the counter (wall-clock microseconds at the sender) must be
within that many seconds of the receiver's wall clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.codec import REPLAY, STALE

DRIFT = 200e-6  # clock drift allowed between sender and receiver, as a fraction of elapsed time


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
    """The receiving end's view of one sender: its session, last counter and clock offset."""

    def __init__(self, max_skew_s: float | None = None) -> None:
        self.max_skew_s = max_skew_s
        self.last_seq: int | None = None
        self.session: int | None = None
        self._offset_s = 0.0
        self._offset_at = 0.0

    def check(
        self, session: int, seq: int, t: float, validity_ms: int, now: float, *, wall: float = 0.0
    ) -> Verdict:
        """Judge a message that has already passed authentication; changes nothing.

        `now` is the receiver's monotonic clock, `wall` its wall clock (used with max_skew_s).
        """
        if self.last_seq is not None and seq <= self.last_seq:
            return Verdict(REPLAY)
        if self.max_skew_s is not None and abs(seq / 1e6 - wall) > self.max_skew_s:
            return Verdict(STALE, age_s=wall - seq / 1e6)
        sample = now - t
        if session == self.session:
            offset = min(self._offset_s + DRIFT * (now - self._offset_at), sample)
        else:
            offset = sample  # first message of a new session: it defines zero delay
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
        self._offset_s = verdict.offset_s
        self._offset_at = verdict.now
