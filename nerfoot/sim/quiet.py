"""Keep pybullet's C-level chatter off our stdout and stderr.

`--json` promises one JSON object on stdout, so while pybullet loads files (URDF warnings
printed with printf) its file descriptor 1 points at a temporary file; bad input promises
one line on stderr, so pybullet's build-time banner, printed on descriptor 2 when it is
imported, goes the same way (`nerfoot.sim.bullet`). What it printed is logged at debug level.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)

_LIBC = ctypes.CDLL(None)


@contextmanager
def c_output_to_log(fd: int = 1) -> Iterator[None]:
    """Within the block, what is written to descriptor `fd` is kept and logged at debug level."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as sink:
        try:
            os.dup2(sink.fileno(), fd)
            yield
        finally:
            _LIBC.fflush(None)
            os.dup2(saved, fd)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace").strip()
            if text:
                log.debug("pybullet said: %s", text.replace("\n", " "))
