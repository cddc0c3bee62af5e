"""One reader thread per camera: keeps only the newest frame, detects stalls, reconnects.

Decoding runs in this thread so the asyncio loop never blocks on a stream; the loop is
told about each new frame through `notify` (called from this thread, so it must be
thread-safe, e.g. `loop.call_soon_threadsafe`). A frame that is replaced before the
daemon took it counts as a drop: the daemon always works on the newest frame.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from edge_runtime.sources.base import CameraSource, Frame, SourceError

log = logging.getLogger(__name__)


@dataclass
class ReaderCounters:
    """What a camera reader has seen (exported as metrics and in /status)."""

    frames: int = 0
    drops: int = 0
    reconnects: int = 0
    stalls: int = 0
    errors: int = 0


class CameraReader:
    """Runs a `CameraSource` in a daemon thread and holds its newest `Frame`."""

    def __init__(
        self, name: str, source: CameraSource, notify: Callable[[], None] | None = None
    ) -> None:
        self.name = name
        self.source = source
        self.config = source.config
        self.counters = ReaderCounters()
        self._notify = notify
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._taken = True
        self._stop = threading.Event()
        self._reopen = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{name}", daemon=True)
        self._last_frame_t = time.monotonic()
        self._stalled = False
        self.connected = False
        self.finished = False

    def start(self) -> None:
        """Start reading."""
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and release the source."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
        self.source.close()

    def take(self) -> Frame | None:
        """The newest frame not taken yet (None if there is none)."""
        with self._lock:
            if self._taken:
                return None
            self._taken = True
            return self._latest

    def latest(self) -> Frame | None:
        """The newest frame, taken or not (for the live view)."""
        with self._lock:
            return self._latest

    def check_stall(self, now: float) -> bool:
        """Whether the stream is stalled (no frame for `stall_s`); counts each stall once
        and asks the thread to reopen the source."""
        stalled = not self.finished and now - self._last_frame_t > self.config.stall_s
        if stalled and not self._stalled:
            self.counters.stalls += 1
            log.warning("camera %s stalled (no frame for %.1f s)", self.name, self.config.stall_s)
            self._reopen.set()
        self._stalled = stalled
        return stalled

    def _publish(self, frame: Frame) -> None:
        with self._lock:
            if not self._taken:
                self.counters.drops += 1
            self._latest = frame
            self._taken = False
        self.counters.frames += 1
        self._last_frame_t = frame.t
        if self._notify is not None:
            self._notify()

    def _open(self) -> bool:
        backoff = self.config.backoff_min_s
        while not self._stop.is_set():
            try:
                self.source.open()
                self.connected = True
                self._reopen.clear()
                return True
            except (SourceError, OSError) as exc:
                self.counters.errors += 1
                log.warning("camera %s: %s; retry in %.1f s", self.name, exc, backoff)
                self._stop.wait(backoff)
                backoff = min(backoff * 2.0, self.config.backoff_max_s)
        return False

    def _run(self) -> None:
        seq = 0
        period = 1.0 / self.config.fps
        if not self._open():
            return
        next_t = time.monotonic()
        while not self._stop.is_set():
            if self._reopen.is_set():
                self.connected = False
                self.counters.reconnects += 1
                if not self._open():
                    return
            try:
                image = self.source.read()
            except SourceError as exc:
                self.counters.errors += 1
                log.warning("camera %s: %s", self.name, exc)
                self._reopen.set()
                continue
            now = time.monotonic()
            if image is None:
                if not self.config.loop:
                    self.finished = True
                    self.connected = False
                    log.info("camera %s: end of stream", self.name)
                    return
                self._reopen.set()
                continue
            if not self.source.paced and now < next_t:
                continue  # live stream faster than the fps cap: skip, never queue
            self._publish(Frame(self.name, image, now, seq))
            seq += 1
            next_t = max(next_t + period, now - period)
            if self.source.paced:
                self._stop.wait(max(0.0, next_t - time.monotonic()))
