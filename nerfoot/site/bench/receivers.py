"""Robot receivers as `nerfoot robot listen --json` processes, and what their setpoints say
about the lease.

Each applied setpoint names the session that sent it (`session`, hex). Only the lease holder
can make a `command` setpoint (the receiver refuses others' velocity: `not_holder`), so the
sessions of the `command` setpoints, in order, are the succession of holders: a change is a
handover. Its gap is the time from the old holder's last command to the new one's first
(the robot stood on its watchdog or the old holder's stop meanwhile).
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import threading
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

log = logging.getLogger(__name__)


@dataclass
class SetpointTally:
    """What one receiver applied and refused, counted since `reset`."""

    reasons: Counter[str] = field(default_factory=Counter)
    rejected: Counter[str] = field(default_factory=Counter)
    handover_gaps_s: list[float] = field(default_factory=list)
    """one gap per handover (a change of the commanding session)"""
    sessions: set[str] = field(default_factory=set)
    """the sessions that commanded (made `command` setpoints)"""
    holder: str | None = None
    last_command_t: float | None = None

    @property
    def handovers(self) -> int:
        """Changes of the commanding session since `reset`."""
        return len(self.handover_gaps_s)

    def add(self, event: dict[str, object]) -> None:
        """One JSON line of `robot listen --json`."""
        if "rejected" in event:
            self.rejected[str(event["rejected"])] += 1
            return
        reason = str(event.get("reason"))
        self.reasons[reason] += 1
        if reason != "command":
            return
        session, t = str(event.get("session")), float(str(event.get("t")))
        if self.last_command_t is not None and session != self.holder:
            self.handover_gaps_s.append(t - self.last_command_t)
        self.holder, self.last_command_t = session, t
        self.sessions.add(session)

    def reset(self) -> None:
        """Count from now on (the holder so far stays known: its next change counts)."""
        self.reasons.clear()
        self.rejected.clear()
        self.handover_gaps_s.clear()
        self.sessions = set() if self.holder is None else {self.holder}


class RobotListener:
    """`nerfoot robot listen --transport zenoh --json` for one robot, a client of the
    router; its setpoints tallied as they come."""

    def __init__(
        self,
        robot: str,
        key_file: Path,
        router: str,
        *,
        timeout_s: float,
        state_file: Path,
        log_path: Path,
    ) -> None:
        self.robot = robot
        self.tally = SetpointTally()
        self._lock = threading.Lock()
        cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "robot", "listen"]
        cmd += ["--transport", "zenoh", "--robot", robot, "--key", str(key_file)]
        cmd += ["--mode", "client", "--connect", router, "--json"]
        cmd += ["--timeout", str(timeout_s), "--state", str(state_file)]
        with log_path.open("a") as err:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        self._reader = threading.Thread(target=self._read, name=f"listen-{robot}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        out: IO[str] | None = self.proc.stdout
        assert out is not None
        for line in out:
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                log.warning("robot %s: not a JSON line: %r", self.robot, line[:80])
                continue
            with self._lock:
                self.tally.add(event)

    def commands(self) -> int:
        """`command` setpoints applied since the last `reset`."""
        with self._lock:
            return self.tally.reasons["command"]

    def reset(self) -> None:
        """Count from now on."""
        with self._lock:
            self.tally.reset()

    def snapshot(self) -> dict[str, Any]:
        """The tally as JSON: setpoints by reason, refusals, handovers and their gaps."""
        with self._lock:
            t = self.tally
            gaps = sorted(t.handover_gaps_s)
            return {
                "setpoints": dict(t.reasons),
                "rejected": dict(t.rejected),
                "handovers": t.handovers,
                "handover_gap_ms_max": round(gaps[-1] * 1e3, 1) if gaps else None,
                "commanding_sessions": len(t.sessions),
            }

    def stop(self) -> None:
        """SIGTERM (the receiver applies its final stop and exits)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._reader.join(5)
