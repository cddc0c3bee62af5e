"""The cameras' handover rule on its own: hysteresis between views of one kind, and a view
of the whole robot before a partial one (the corridor test drives it in a daemon)."""

from __future__ import annotations

import pytest

from edge_runtime.perception.handover import Handover
from edge_runtime.perception.tracker import Tracker
from nerfoot.geometry import Pose2D

pytestmark = pytest.mark.gateway


def trackers() -> dict[str, Tracker]:
    """Two cameras, each with a confirmed live track of the robot at t = 0.2."""
    out = {}
    for cam in ("a", "b"):
        tracker = Tracker(0.5, 0.5, confirm_hits=3)
        for k in range(3):
            tracker.update(Pose2D(1.0, 0.0, 0.0), 0.1 * k, 0.9)
        out[cam] = tracker
    return out


def test_a_clearly_better_view_of_the_same_kind_takes_over() -> None:
    handover, tracks = Handover("r1", hysteresis=1.3), trackers()
    assert handover.choose(tracks, {"a": 1000.0, "b": 800.0}, 0.25) == "a"
    assert handover.choose(tracks, {"a": 1000.0, "b": 1250.0}, 0.25) == "a"  # within 1.3
    assert handover.choose(tracks, {"a": 1000.0, "b": 1400.0}, 0.25) == "b"
    assert handover.handovers == 1


def test_a_whole_view_takes_over_from_a_partial_one_at_once_and_keeps_it() -> None:
    handover, tracks = Handover("r1", hysteresis=1.3), trackers()
    both = {"a": True, "b": True}
    assert handover.choose(tracks, {"a": 1000.0, "b": 500.0}, 0.25, both) == "a"
    # a fades behind furniture: still the larger mask, but no longer the whole robot
    partial = {"a": False, "b": True}
    assert handover.choose(tracks, {"a": 900.0, "b": 500.0}, 0.25, partial) == "b"
    # a whole again and larger, but not 1.3 times b's: b keeps control
    assert handover.choose(tracks, {"a": 600.0, "b": 500.0}, 0.25, both) == "b"
    # neither whole: the scores decide, with the hysteresis
    neither = {"a": False, "b": False}
    assert handover.choose(tracks, {"a": 600.0, "b": 500.0}, 0.25, neither) == "b"
    assert handover.choose(tracks, {"a": 700.0, "b": 500.0}, 0.25, neither) == "a"
