"""Keep pybullet's C-level chatter (URDF warnings printed with printf) off our stdout.

`--json` promises one JSON object on stdout, so while pybullet loads files its file
descriptor 1 points at a temporary file; what it printed is logged at debug level.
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
def c_stdout_to_log() -> Iterator[None]:
    """Within the block, what is written to descriptor 1 is kept and logged at debug level."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile() as sink:
        try:
            os.dup2(sink.fileno(), 1)
            yield
        finally:
            _LIBC.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace").strip()
            if text:
                log.debug("pybullet said: %s", text.replace("\n", " "))
