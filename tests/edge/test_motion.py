"""The motion check: a footprint that does not move the way the robot was commanded."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edge_runtime.motion import MIN_OBSERVATIONS, POSE_NOISE_FRACTION, YAW_NOISE_RAD, MotionCheck
from nerfoot.geometry import Pose2D

pytestmark = pytest.mark.gateway

EXTENT_M = 0.7
FPS = 15.0


def _check(window_s: float = 1.5) -> MotionCheck:
    return MotionCheck(
        EXTENT_M, v_max=0.5, a_max=1.0, w_max=1.5, alpha_max=3.0, window_s=window_s, latency_s=0.3
    )


def _run(
    check: MotionCheck,
    v_cmd: float,
    v_seen: float,
    seconds: float,
    *,
    yaw: float = 0.0,
    w: tuple[float, float] = (0.0, 0.0),
) -> bool:
    """Command `v_cmd` and show a footprint moving at `v_seen` (m/s, along `yaw`) at FPS,
    commanded to turn at `w[0]` and seen turning at `w[1]` (rad/s, in place when v is 0);
    whether the check found a mismatch at any frame."""
    found = False
    for i in range(int(seconds * FPS)):
        t = i / FPS
        check.command(t, v_cmd, w[0])
        d = v_seen * t
        check.observe(t, Pose2D(d * math.cos(yaw), d * math.sin(yaw), yaw + w[1] * t))
        found = check.mismatch(t) or found
    return found


def test_motion_as_commanded_passes() -> None:
    assert not _run(_check(), 0.5, 0.5, 3.0)
    assert not _run(_check(), -0.3, -0.3, 3.0, yaw=2.0)  # reversing, another heading
    assert not _run(_check(), 0.5, 0.6, 3.0)  # a little faster: odometry scale
    assert not _run(_check(), 0.0, 0.0, 3.0)  # standing still when stopped
    assert not _run(_check(), 0.0, 0.0, 3.0, w=(1.2, 1.2))  # turning in place
    assert not _run(_check(), 0.0, 0.0, 3.0, w=(-0.6, -0.5))
    assert not _run(_check(), 0.3, 0.3, 3.0, w=(0.4, 0.4))  # an arc


def test_a_commanded_turn_not_shown_is_a_mismatch() -> None:
    assert _run(_check(), 0.0, 0.0, 2.0, w=(1.2, 0.0))
    assert _run(_check(), 0.0, 0.0, 2.0, w=(1.0, -1.0))  # the other way round


def test_turning_while_sent_stops_is_a_mismatch() -> None:
    assert _run(_check(), 0.0, 0.0, 2.0, w=(0.0, 1.0))


def test_commanded_motion_not_shown_is_a_mismatch() -> None:
    check = _check()
    assert _run(check, 0.5, 0.0, 1.5)
    assert check.holding(1.5) and not check.holding(4.0)  # the stop lasts one window


def test_motion_against_the_command_is_a_mismatch() -> None:
    assert _run(_check(), 0.4, -0.4, 1.5)  # backwards
    assert _run(_check(), 0.0, 0.3, 1.5)  # moving while it is sent stops
    assert _run(_check(), 0.2, 0.8, 1.5)  # far faster than it was allowed


def test_a_crawl_is_judged_over_a_longer_window() -> None:
    # 0.1 m/s: 40 % of the robot's size takes ~2.8 s, beyond the 1.5 s window
    assert not _run(_check(), 0.1, 0.0, 3.0)
    assert _run(_check(window_s=4.0), 0.1, 0.0, 4.0)


def test_latency_and_acceleration_are_allowed_for() -> None:
    """The robot starts moving `latency` after the command, and coasts to a stop."""
    check, latency, found = _check(), 0.25, False
    x, v = 0.0, 0.0
    for i in range(int(4.0 * FPS)):
        t = i / FPS
        v_cmd = min(0.5, 1.0 * t) if t < 2.0 else 0.0  # the limiter's ramp, then a stop
        check.command(t, v_cmd, 0.0)
        target = min(0.5, 1.0 * (t - latency)) if latency <= t < 2.0 + latency else 0.0
        v += max(-1.0 / FPS, min(1.0 / FPS, max(target, 0.0) - v))  # a_max = 1 m/s^2
        x += v / FPS
        check.observe(t, Pose2D(x, 0.0, 0.0))
        found = check.mismatch(t) or found
    assert not found


@pytest.mark.parametrize("v", [0.0, 0.3])
def test_pose_noise_within_its_bound_never_fires(v: float) -> None:
    rng = random.Random(0)
    check, found = _check(), False
    for i in range(int(20 * FPS)):
        t = i / FPS
        check.command(t, v, 0.0)
        # a position error anywhere within the bound, uniformly over the disc
        r, a = POSE_NOISE_FRACTION * EXTENT_M * math.sqrt(rng.random()), rng.uniform(0, 6.3)
        yaw = rng.uniform(-YAW_NOISE_RAD, YAW_NOISE_RAD)
        pose = Pose2D(v * t + r * math.cos(a), r * math.sin(a), yaw)
        check.observe(t, pose)
        found = check.mismatch(t) or found
    assert not found


def test_few_or_non_finite_observations_are_not_judged() -> None:
    check = _check()
    for i in range(MIN_OBSERVATIONS - 1):
        check.command(i, 0.5, 1.0)
        check.observe(i, Pose2D(0.0, 0.0, 0.0))
    assert not check.mismatch(2.0)
    check.observe(2.0, Pose2D(math.nan, 0.0, 0.0))
    assert not check.mismatch(2.0)


def test_reset_forgets_the_other_cameras_frame() -> None:
    check = _check()
    for i in range(10):
        check.command(i / FPS, 0.0, 0.0)
        check.observe(i / FPS, Pose2D(0.0, 0.0, 0.0))
    check.reset()  # another camera: its floor frame puts the robot elsewhere
    for i in range(10, 20):
        check.command(i / FPS, 0.0, 0.0)
        check.observe(i / FPS, Pose2D(2.0, 1.0, 3.0))
        assert not check.mismatch(i / FPS)


any_float = st.floats(allow_nan=True, allow_infinity=True)
Event = tuple[bool, float, float, float, float]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.booleans(), st.floats(0, 100), any_float, any_float, any_float), max_size=60
    )
)
def test_never_raises_whatever_it_is_fed(events: list[Event]) -> None:
    check = _check()
    for is_command, t, a, b, c in sorted(events, key=lambda e: e[1]):
        if is_command:
            check.command(t, a if math.isfinite(a) else 0.0, b if math.isfinite(b) else 0.0)
        else:
            check.observe(t, Pose2D(a, b, c))
        assert check.mismatch(t) in (True, False)


def test_headings_near_the_float_limit_do_not_raise() -> None:
    # finite, so observed, but their difference overflows to infinity (no sine): found by
    # the fuzz test above in the gateway environment's rerun
    check = _check()
    for i, yaw in enumerate((1.7e308, -1.7e308, 1.7e308, -1.7e308)):
        check.command(i / FPS, 0.5, 0.0)
        check.observe(i / FPS, Pose2D(0.0, 0.0, yaw))
        assert check.mismatch(i / FPS) in (True, False)
