"""How many CPU threads the trainer's stages use."""

from __future__ import annotations

import os


def cpu_threads() -> int:
    """Threads for a stage's parallel work, from NERFOOT_THREADS (default 2, a gateway
    laptop's cores)."""
    return max(1, int(os.environ.get("NERFOOT_THREADS", "2")))
