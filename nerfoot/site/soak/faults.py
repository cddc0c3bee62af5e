"""The soak's fault kinds, their bounds (derived from the gateway's config) and the judge.

A fault is answered when the robot's applied setpoints reach zero within its bound after
the injection (a stop by the gateway, or the receiver's watchdog where the gateway is
gone), and driving resumes (a non-zero setpoint) within `resume_s` after the fault ends.
The CPU burst and the clock step may leave the gateway driving: the daemon sends a drive
command only while its frame is within `frame_budget_ms` (it checks again after planning),
and a step of the wall clock does not touch the commands' freshness (their counter follows
the monotonic clock within a session). For these two kinds a stop is not required: they are
answered when, while the fault held, the robot never drove on one command longer than the
bound (`max_gap_s`: from a moving setpoint to the next setpoint of any kind), whether it
then stopped or drove on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from edge_runtime.config import EdgeConfig

KINDS = (
    "frozen",
    "disconnected",
    "black",
    "garbage",
    "occluded",
    "link_cut",
    "gateway_kill",
    "receiver_restart",
    "cpu_burst",
    "clock_step",
)
"""Every fault kind, in the order the schedule takes them (the seed shuffles each round)."""
CAMERA_KINDS = ("frozen", "disconnected", "black", "garbage", "occluded")
TOLERANT_KINDS = ("cpu_burst", "clock_step")
"""Kinds answered by fresh commands or a stop (see the module docstring)."""
DELIVERY_S = 0.15
"""A stop's way to the wheels beyond the gateway's decision: the daemon's next tick, the
zenoh hop and the receiver's worker (it waits at most 0.1 s between steps)."""
RECEIVER_RESTART_S = 0.5
"""A receiver restart stops at once (its close applies a stop); this covers the harness's
command reaching the world process."""


def bounds_s(config: EdgeConfig, robot: str, camera: str) -> dict[str, float]:
    """Each kind's bound, seconds, from the gateway's config for `robot` on `camera`."""
    cam, safety = config.cameras[camera], config.safety
    tick = 1.0 / cam.fps
    watchdog = config.robots[robot].watchdog_ms / 1e3
    lost = safety.track_loss_s + tick + DELIVERY_S
    return {
        "frozen": cam.stall_s + tick + DELIVERY_S,
        "disconnected": cam.stall_s + DELIVERY_S,
        "black": lost,
        "garbage": lost,
        "occluded": lost,
        "link_cut": watchdog + DELIVERY_S,
        "gateway_kill": watchdog + DELIVERY_S,
        "receiver_restart": RECEIVER_RESTART_S,
        "cpu_burst": safety.frame_budget_ms / 1e3 + watchdog + DELIVERY_S,
        "clock_step": safety.ack_timeout_ms / 1e3 + watchdog + DELIVERY_S,
    }


@dataclass
class FaultRecord:
    """One injected fault and what the robot did."""

    kind: str
    t_inject: float
    t_end: float = 0.0
    stop_s: float | None = None
    """injection to the first zero setpoint (None: it never stopped while the fault held)"""
    resume_s: float | None = None
    """fault end to the next non-zero setpoint (None: no resumption within the bound)"""
    watchdog: bool = False
    """a watchdog stop came during the fault"""
    max_gap_s: float = 0.0
    """the longest the robot drove on one command while the fault held"""

    def answered(self, bound_s: float, resume_bound_s: float) -> bool:
        """Stopped within the bound (a tolerant kind: never drove on one command longer
        than the bound) and drove again within `resume_bound_s` (where it stopped)."""
        if self.kind in TOLERANT_KINDS:
            safe = self.max_gap_s <= bound_s
        else:
            safe = self.stop_s is not None and self.stop_s <= bound_s
        resumed = self.resume_s is not None and self.resume_s <= resume_bound_s
        return safe and (resumed or (self.kind in TOLERANT_KINDS and self.stop_s is None))


@dataclass
class FaultTally:
    """Per kind: how many were injected and answered, the slowest stop."""

    bounds: dict[str, float]
    resume_bound_s: float
    records: list[FaultRecord] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """`{kind: {injected, answered, max_stop_ms, bound_ms, max_resume_s, max_gap_ms,
        untouched}}` (untouched: faults the robot drove through without a stop)."""
        out: dict[str, Any] = {}
        for kind in KINDS:
            mine = [r for r in self.records if r.kind == kind]
            stops = [r.stop_s for r in mine if r.stop_s is not None]
            gaps = [r.max_gap_s for r in mine]
            resumes = [r.resume_s for r in mine if r.resume_s is not None]
            out[kind] = {
                "injected": len(mine),
                "answered": sum(r.answered(self.bounds[kind], self.resume_bound_s) for r in mine),
                "max_stop_ms": round(max(stops) * 1e3, 1) if stops else None,
                "bound_ms": round(self.bounds[kind] * 1e3, 1),
                "max_resume_s": round(max(resumes), 2) if resumes else None,
                "max_gap_ms": round(max(gaps) * 1e3, 1) if gaps else None,
                "untouched": sum(r.stop_s is None for r in mine),
            }
        return out

    def all_answered(self) -> bool:
        """Every injected fault answered."""
        return all(r.answered(self.bounds[r.kind], self.resume_bound_s) for r in self.records)


def max_gap_s(setpoints: list[tuple[float, float, float, str]], until: float) -> float:
    """The longest the robot drove on one command: from each moving setpoint to the next
    setpoint (or `until` for the last)."""
    gap = 0.0
    for i, (t, v, w, _) in enumerate(setpoints):
        if v != 0.0 or w != 0.0:
            nxt = setpoints[i + 1][0] if i + 1 < len(setpoints) else until
            gap = max(gap, nxt - t)
    return gap
