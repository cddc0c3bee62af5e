"""Is the robot acting on what this gateway sends? Judged from the robot's signed status.

The receiver's status reply carries the counter of the last frame it accepted (`last_seq`)
and how many it rejected. `drivers.CommandLink.unacked_s` turns the first into an age: how
long our oldest unacknowledged frame has waited. Two ways a link goes wrong, both a stop:

- `robot_rejects`: the robot refuses our frames. Its rejected count rises while our
  frames go unacknowledged, or it reports a `last_seq` above anything we sent on this link
  (it accepted a counter ahead of ours, e.g. from a gateway whose clock ran ahead: every
  frame of ours is now a replay to it). Recovery: docs/operations.md, "Recovering a robot".
- `link_delay`: frames unacknowledged longer than `safety.ack_timeout_ms` without the
  robot reporting rejections (no status at all, or acknowledgements late). This also
  bounds a slowly growing delay that the robot's own clock check cannot see. A link whose
  robot has acknowledged nothing yet is `link_delay` too: no velocity goes out before the
  robot has shown it takes this gateway's frames (the stops meanwhile earn the first
  acknowledgement within a status period).

Pure on purpose (no I/O, the caller passes what the link knows), so it is unit-tested alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers import RobotStatus
from edge_runtime.safety import StopReason


@dataclass(frozen=True)
class AckVerdict:
    """The acknowledgement state of one robot's link at one instant."""

    reason: StopReason | None
    """ROBOT_REJECTS, LINK_DELAY or None"""
    unacked_s: float
    rejected: int | None
    """the robot's own count of rejected frames (None: no status yet)"""
    state: str | None
    """the robot's reported state (stopped, moving, estopped; None: no status yet)"""


class AckMonitor:
    """Tracks one robot link's acknowledgements against a timeout."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._baseline: int | None = None
        """the robot's rejected count when it last acknowledged us (or in its first status)"""

    def update(
        self,
        unacked_s: float,
        status: RobotStatus | None,
        last_sent_seq: int,
        acknowledged: bool = True,
    ) -> AckVerdict:
        """Judge the link now: `unacked_s` from `CommandLink.unacked_s`, `status` the latest
        authentic status, `last_sent_seq` the counter of the newest frame sent on the link,
        `acknowledged` whether the robot ever acknowledged a frame of this link."""
        rejected = None if status is None else status.rejected
        # counters are microseconds of the sender's clock: a frame still on its way back from
        # the link's thread is newer than `last_sent_seq` by far less than the timeout, so an
        # acknowledgement ahead by more came from a counter we never reached
        ahead = (
            status is not None
            and last_sent_seq > 0
            and status.last_seq - last_sent_seq > self.timeout_s * 1e6
        )
        late = not unacked_s <= self.timeout_s
        if rejected is not None and (self._baseline is None or (not late and not ahead)):
            self._baseline = rejected  # the count when the robot last took our frames
        rising = rejected is not None and self._baseline is not None and rejected > self._baseline
        reason = None
        if ahead or (late and rising):
            reason = StopReason.ROBOT_REJECTS
        elif late or not acknowledged:
            reason = StopReason.LINK_DELAY
        state = None if status is None else status.state.name.lower()
        return AckVerdict(reason, unacked_s, rejected, state)
