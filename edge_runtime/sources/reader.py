"""One reader thread per camera: keeps only the newest frame, detects stalls, reconnects.

Decoding runs in this thread so the asyncio loop never blocks on a stream; the loop is
told about each new frame through `notify` (called from this thread, so it must be
thread-safe, e.g. `loop.call_soon_threadsafe`). A frame that is replaced before the
daemon took it counts as a drop: the daemon always works on the newest frame.

A frozen camera (a stuck encoder, a decoder handing back its last picture) delivers the
same picture again and again, each with a fresh read time. Such a repeat is not published:
an image whose content digest equals the previous one's, or whose stream timestamp (where
the source has one) does not advance, only counts in `repeats`. To the daemon the camera
then delivers nothing: its frames go stale and the stall logic reopens the source.
"""

from __future__ import annotations

import hashlib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from edge_runtime.sources.base import CameraSource, Frame, Image, SourceError

log = logging.getLogger(__name__)

DIGEST_ROW_STRIDE = 4
"""The digest reads every 4th image row, full width: 1.1 ms per 1080p BGR frame against
4.2 ms for every row (blake2b, one core of the dev box). Sound for the purpose: a repeated
picture always has an equal digest; a new picture that differed only in skipped rows would
be taken for a repeat, which stops the robot (never the reverse), and sensor noise changes
every row of a real camera's picture."""


def image_digest(image: Image) -> bytes:
    """A 128-bit digest of an image's shape and every DIGEST_ROW_STRIDE-th row."""
    rows = np.ascontiguousarray(image[::DIGEST_ROW_STRIDE])
    h = hashlib.blake2b(repr(image.shape).encode(), digest_size=16)
    h.update(rows.data)
    return h.digest()


def stream_reading(stream_ms: float | None) -> float | None:
    """A source's `stream_ms` as a clock reading: None where it has none (None, not finite,
    or <= 0, as `CameraSource.stream_ms` says)."""
    if stream_ms is None or not math.isfinite(stream_ms) or stream_ms <= 0.0:
        return None
    return stream_ms


class RepeatCheck:
    """Tells a repeated picture from a new one: the same content digest as the previous
    image, or a stream timestamp (where the source has one) that did not advance."""

    def __init__(self) -> None:
        self._last_digest: bytes | None = None
        self._last_stream_ms: float | None = None

    def restart(self) -> None:
        """Forget the stream timestamp: a reopened stream restarts its clock."""
        self._last_stream_ms = None

    def repeated(self, image: Image, stream_ms: float | None) -> bool:
        """Whether `image` (read at `stream_ms`) repeats the previous one; remembers it."""
        stuck = False
        reading = stream_reading(stream_ms)
        if reading is not None:
            stuck = self._last_stream_ms is not None and reading <= self._last_stream_ms
            self._last_stream_ms = reading
        digest = image_digest(image)
        same = digest == self._last_digest
        self._last_digest = digest
        return stuck or same


@dataclass
class ReaderCounters:
    """What a camera reader has seen (exported as metrics and in /status)."""

    frames: int = 0
    drops: int = 0
    reconnects: int = 0
    stalls: int = 0
    errors: int = 0
    repeats: int = 0
    """images refused as repeats of the previous one (a frozen camera)"""


class CameraReader:
    """Runs a `CameraSource` in a daemon thread and holds its newest `Frame`."""

    def __init__(
        self,
        name: str,
        source: CameraSource,
        notify: Callable[[], None] | None = None,
        decoded: Callable[[float], None] | None = None,
    ) -> None:
        """`notify()` is called on every new frame; `decoded(seconds)` with how long each
        read that gave a picture took (the decode, and for a live stream its wait)."""
        self.name = name
        self._fields = {"camera": name}
        """the structured log fields of this camera's events (nerfoot.logs)"""
        self.source = source
        self.config = source.config
        self.counters = ReaderCounters()
        self._notify = notify
        self._decoded = decoded
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._taken = True
        self._stop = threading.Event()
        self._reopen = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{name}", daemon=True)
        self._last_frame_t = time.monotonic()
        self._stalled = False
        self._repeats = RepeatCheck()
        self.connected = False
        self.finished = False
        self._beat_t = time.monotonic()
        """when the thread last went round its loop (or began a deliberate wait)"""
        self._resting_until = 0.0
        """the end of a deliberate wait (reconnect backoff, pacing): not a hang"""

    def progressing(self, now: float, limit_s: float) -> bool:
        """Whether the thread is making progress: it went round its loop within `limit_s`,
        is in a deliberate wait, has not started, or ended at the end of its stream. A
        thread that died of an error, or is stuck inside a source call, is not (the
        systemd watchdog's test, `edge_runtime.service`)."""
        if not self._thread.is_alive():
            return self.finished or self._thread.ident is None or self._stop.is_set()
        return now - self._beat_t <= limit_s or now <= self._resting_until

    def _rest(self, seconds: float) -> None:
        """A deliberate wait of `seconds` (ended early by `stop`)."""
        now = time.monotonic()
        self._beat_t, self._resting_until = now, now + seconds
        self._stop.wait(seconds)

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
            log.warning(
                "camera %s stalled (no frame for %.1f s)",
                self.name,
                self.config.stall_s,
                extra=self._fields,
            )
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
            self._beat_t = time.monotonic()
            try:
                self.source.open()
                self._repeats.restart()
                self.connected = True
                self._reopen.clear()
                return True
            except (SourceError, OSError) as exc:
                self.counters.errors += 1
                log.warning(
                    "camera %s: %s; retry in %.1f s", self.name, exc, backoff, extra=self._fields
                )
                self._rest(backoff)
                backoff = min(backoff * 2.0, self.config.backoff_max_s)
        return False

    def _run(self) -> None:
        seq = 0
        period = 1.0 / self.config.fps
        if not self._open():
            return
        next_t = time.monotonic()
        while not self._stop.is_set():
            self._beat_t = time.monotonic()
            if self._reopen.is_set():
                self.connected = False
                self.counters.reconnects += 1
                if not self._open():
                    return
            began = time.perf_counter()
            try:
                image = self.source.read()
            except SourceError as exc:
                self.counters.errors += 1
                log.warning("camera %s: %s", self.name, exc, extra=self._fields)
                self._reopen.set()
                continue
            now = time.monotonic()
            if image is not None and self._decoded is not None:
                self._decoded(time.perf_counter() - began)
            if image is None:
                if not self.config.loop:
                    self.finished = True
                    self.connected = False
                    log.info("camera %s: end of stream", self.name, extra=self._fields)
                    return
                self._reopen.set()
                continue
            if not self.source.paced and now < next_t:
                continue  # live stream faster than the fps cap: skip, never queue
            if self._repeats.repeated(image, self.source.stream_ms()):
                self._count_repeat()
            else:
                self._publish(Frame(self.name, image, now, seq))
                seq += 1
            next_t = max(next_t + period, now - period)
            if self.source.paced:
                self._rest(max(0.0, next_t - time.monotonic()))

    def _count_repeat(self) -> None:
        self.counters.repeats += 1
        n = self.counters.repeats
        if n & (n - 1) == 0:  # logged at 1, 2, 4, 8...: a frozen camera must not flood the log
            log.warning(
                "camera %s: picture repeated (%d so far), not a new frame",
                self.name,
                n,
                extra=self._fields,
            )
