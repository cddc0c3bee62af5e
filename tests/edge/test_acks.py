"""Acknowledgement checks on the robot's signed status: robot_rejects and link_delay."""

from __future__ import annotations

import pytest

from drivers import RobotState, RobotStatus
from edge_runtime.acks import AckMonitor
from edge_runtime.safety import StopReason

pytestmark = pytest.mark.gateway

NOW_US = 1_766_000_000_000_000  # a counter: the sender's wall clock in microseconds


def _status(last_seq: int, rejected: int, state: RobotState = RobotState.STOPPED) -> RobotStatus:
    return RobotStatus(state, 0.0, 0.0, last_seq, rejected, seq=1, t=0.0)


def test_a_link_that_sent_nothing_is_not_unacknowledged() -> None:
    verdict = AckMonitor(0.5).update(0.0, None, 0)
    assert verdict.reason is None and verdict.rejected is None and verdict.state is None


def test_no_velocity_before_the_first_acknowledgement() -> None:
    monitor = AckMonitor(0.5)
    assert monitor.update(0.0, None, 0, acknowledged=False).reason is StopReason.LINK_DELAY
    status = _status(NOW_US, 0)
    assert monitor.update(0.05, status, NOW_US, acknowledged=False).reason is StopReason.LINK_DELAY
    assert monitor.update(0.05, status, NOW_US, acknowledged=True).reason is None


def test_acknowledged_frames_are_healthy() -> None:
    monitor = AckMonitor(0.5)
    verdict = monitor.update(0.1, _status(NOW_US, 3, RobotState.MOVING), NOW_US + 50_000)
    assert verdict.reason is None and verdict.rejected == 3 and verdict.state == "moving"


def test_no_acknowledgement_is_link_delay() -> None:
    monitor = AckMonitor(0.5)
    assert monitor.update(0.6, None, NOW_US).reason is StopReason.LINK_DELAY
    assert monitor.update(0.6, _status(NOW_US - 10**6, 0), NOW_US).reason is StopReason.LINK_DELAY
    assert monitor.update(0.2, _status(NOW_US, 0), NOW_US).reason is None  # acks caught up


def test_rejections_rising_while_unacknowledged_is_robot_rejects() -> None:
    monitor = AckMonitor(0.5)
    assert monitor.update(0.1, _status(NOW_US, 7), NOW_US).reason is None
    verdict = monitor.update(0.7, _status(NOW_US, 12), NOW_US + 700_000)
    assert verdict.reason is StopReason.ROBOT_REJECTS and verdict.rejected == 12
    # junk the robot rejected earlier, before it stopped answering, is no evidence
    assert AckMonitor(0.5).update(0.7, _status(NOW_US, 12), NOW_US).reason is (
        StopReason.LINK_DELAY
    )


def test_robot_that_accepted_a_counter_ahead_of_ours_is_robot_rejects() -> None:
    """A gateway clock 30 days fast, then corrected: the robot took a counter we will not
    reach for a month, so every frame of ours is a replay to it (issue 25, finding 7)."""
    ahead = NOW_US + 30 * 86_400 * 10**6
    monitor = AckMonitor(0.5)
    # unacked_s reads 0: the link takes a last_seq above all it sent as acknowledging all
    assert monitor.update(0.0, _status(ahead, 0), NOW_US).reason is StopReason.ROBOT_REJECTS
    # a frame acknowledged an instant before we recorded its counter is not "ahead"
    assert monitor.update(0.0, _status(NOW_US + 5_000, 0), NOW_US).reason is None
