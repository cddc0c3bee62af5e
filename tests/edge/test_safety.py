"""The safety supervisor names the right reason to stop; limits always hold."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from edge_runtime.config import LimitsConfig, SafetyConfig
from edge_runtime.safety import Facts, Limiter, SafetySupervisor, StopReason

pytestmark = pytest.mark.gateway

OK = Facts(
    now=10.0,
    bundle_ok=True,
    ready=True,
    estop=False,
    transport_ok=True,
    frame_t=9.95,
    inference_s=0.01,
    track_t=9.95,
    confidence=0.9,
)


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"bundle_ok": False}, StopReason.BUNDLE_INVALID),
        ({"estop": True}, StopReason.ESTOP),
        ({"transport_ok": False}, StopReason.TRANSPORT_ERROR),
        ({"ready": False}, StopReason.NOT_READY),
        ({"frame_t": 9.7}, StopReason.STALE_FRAME),
        ({"frame_t": None}, StopReason.STALE_FRAME),
        ({"inference_s": 0.2}, StopReason.INFERENCE_OVERRUN),
        ({"track_t": 9.0}, StopReason.LOST_TRACK),
        ({"track_t": None}, StopReason.LOST_TRACK),
        ({"confidence": 0.2}, StopReason.LOW_CONFIDENCE),
        ({"robot_rejects": True}, StopReason.ROBOT_REJECTS),
        ({"link_delay": True}, StopReason.LINK_DELAY),
        ({"motion_mismatch": True}, StopReason.MOTION_MISMATCH),
        # NaN anywhere is a stop: a NaN comparison is always False (issue 25, finding 8)
        ({"confidence": math.nan}, StopReason.LOW_CONFIDENCE),
        ({"frame_t": math.nan}, StopReason.STALE_FRAME),
        ({"inference_s": math.nan}, StopReason.INFERENCE_OVERRUN),
        ({"track_t": math.nan}, StopReason.LOST_TRACK),
        ({"track_t": math.inf}, StopReason.LOST_TRACK),
    ],
)
def test_each_reason(change: dict[str, object], reason: StopReason) -> None:
    supervisor = SafetySupervisor(SafetyConfig())
    assert supervisor.check(OK) is None
    assert supervisor.check(dataclasses.replace(OK, **change)) is reason  # type: ignore[arg-type]


def test_most_important_reason_wins() -> None:
    facts = dataclasses.replace(OK, estop=True, frame_t=None, confidence=0.0)
    assert SafetySupervisor(SafetyConfig()).check(facts) is StopReason.ESTOP


def test_estop_outranks_everything() -> None:
    """An e-stopped robot is reported (and stopped) as e-stopped whatever else fails: a
    routine reason must never stand in for it (issue 25, finding 1)."""
    facts = dataclasses.replace(
        OK, estop=True, bundle_ok=False, transport_ok=False, robot_rejects=True
    )
    assert SafetySupervisor(SafetyConfig()).check(facts) is StopReason.ESTOP


LIMITS = LimitsConfig(v_max=0.5, w_max=1.0, a_max=1.0, alpha_max=2.0)
finite = st.floats(-10, 10)


@given(v=finite, w=finite, pv=st.floats(-0.5, 0.5), pw=st.floats(-1, 1), dt=st.floats(0, 1))
def test_limits_always_hold(v: float, w: float, pv: float, pw: float, dt: float) -> None:
    cv, cw = Limiter(LIMITS).apply(v, w, (pv, pw), dt)
    assert abs(cv) <= LIMITS.v_max + 1e-12 and abs(cw) <= LIMITS.w_max + 1e-12
    assert abs(cv - pv) <= LIMITS.a_max * dt + 1e-9
    assert abs(cw - pw) <= LIMITS.alpha_max * dt + 1e-9


def test_reverse_only_where_v_min_allows() -> None:
    assert Limiter(LIMITS).apply(-0.3, 0.0, (0.0, 0.0), 1.0) == (0.0, 0.0)
    backs = LimitsConfig(v_max=0.5, w_max=1.0, v_min=-0.2)
    assert Limiter(backs).apply(-0.3, 0.0, (0.0, 0.0), 1.0) == (-0.2, 0.0)
    with pytest.raises(ValueError, match="faster than v_max"):
        LimitsConfig(v_max=0.5, w_max=1.0, v_min=-0.6)


def test_nan_becomes_zero() -> None:
    assert Limiter(LIMITS).apply(math.nan, math.inf, (0.0, 0.0), 1.0) == (0.0, 0.0)
