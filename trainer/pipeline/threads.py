"""How many CPU threads the trainer's stages use."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def cpu_threads() -> int:
    """Threads for a stage's parallel work, from NERFOOT_THREADS (default 2, a gateway
    laptop's cores)."""
    return max(1, int(os.environ.get("NERFOOT_THREADS", "2")))


def thread_map(fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
    """`fn` over `items` in `cpu_threads()` threads, the results in order as they come.

    For independent work that spends its time in NumPy and OpenCV, which release the GIL.
    """
    with ThreadPoolExecutor(cpu_threads()) as pool:
        yield from pool.map(fn, items)
