"""CPU time of a process from /proc/<pid>/stat (Linux), for the bench's per-process CPU."""

from __future__ import annotations

import os
from pathlib import Path

_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
_UTIME = 11
"""utime's index among the fields after the command name: proc(5) numbers the fields from
1, pid and comm first, so field 3 (state) is index 0, utime (14) index 11 and stime (15)
index 12."""


def cpu_seconds(pid: int) -> float | None:
    """User plus system CPU seconds `pid` has used so far (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # the command name is in parentheses and may hold spaces: split after its last ')'
    fields = text[text.rindex(")") + 2 :].split()
    return (int(fields[_UTIME]) + int(fields[_UTIME + 1])) / _TICKS_PER_S


def machine_busy_seconds() -> float:
    """CPU seconds every core of the machine has been busy so far, all processes (the
    `cpu` line of /proc/stat: everything but idle and iowait)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle, iowait = fields[3], fields[4]
    return (sum(fields[:8]) - idle - iowait) / _TICKS_PER_S
