"""Keep pybullet's C-level chatter (URDF warnings printed with printf) off our stdout.

`--json` promises one JSON object on stdout, so while pybullet loads files its stdout is
pointed at stderr, where logs belong, and C's buffer is flushed before it is pointed back.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

_LIBC = ctypes.CDLL(None)


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Within the block, anything written to file descriptor 1 goes to descriptor 2."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        _LIBC.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
