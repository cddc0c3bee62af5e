"""The freshness rules on their own: the restored floor, and which end learns its clock
offset across sessions (the robot, against gateway wall clocks) or per session (the
gateway, against robot clocks that need not be right)."""

from __future__ import annotations

import pytest

from drivers.freshness import Freshness

pytestmark = pytest.mark.gateway

US = 10**6


def accept(fresh: Freshness, session: int, seq: int, now: float, validity_ms: int = 200) -> str:
    """'ok' (committed) or the rejection reason."""
    verdict = fresh.check(session, seq, validity_ms, now)
    if verdict.reason is not None:
        return verdict.reason
    fresh.commit(verdict)
    return "ok"


@pytest.mark.parametrize(("across", "expected"), [(True, "stale"), (False, "ok")])
def test_a_new_session_with_a_larger_offset(across: bool, expected: str) -> None:
    """Session 2 starts 2 s after session 1 ended, its counter 1.5 s behind: a link delaying
    it by 1.5 s, or a sender whose wall clock came back 1.5 s slow."""
    fresh = Freshness(across_sessions=across)
    assert accept(fresh, 1, 1000 * US, now=50.0) == "ok"
    assert accept(fresh, 2, 1000 * US + 500_000, now=52.0) == expected


def test_nothing_at_or_below_the_floor_passes() -> None:
    fresh = Freshness(floor=1000 * US)
    assert accept(fresh, 1, 1000 * US, now=50.0) == "replay"
    assert accept(fresh, 1, 1000 * US + 1, now=50.0) == "ok"


def test_drift_below_the_allowance_is_accepted() -> None:
    """A clock running 150 ppm slow for an hour, against the 200 ppm allowance."""
    fresh = Freshness()
    assert accept(fresh, 1, 1000 * US, now=0.0) == "ok"
    hour = 3600.0
    assert accept(fresh, 1, round((1000 + hour - 150e-6 * hour) * US), now=hour) == "ok"
