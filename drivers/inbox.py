"""The receiver's bounded input: authentic messages and rejections kept in separate rooms.

The transport thread authenticates each unit (cheap: lengths, robot id, one HMAC) and puts
the outcome here; the worker thread takes it. Junk costs the transport thread a tag check
and the worker at most one count per rejection kept; it lands in its own room, so a flood
of it can fill only that room and never push out an authentic frame. Both rooms are
bounded, so memory is too:

* junk room full: new rejections are dropped and counted (their reason is lost, their
  number is not: the robot's status reports it);
* authentic room full (the worker is stalled): the oldest frame is dropped and counted,
  since a newer command supersedes it and its validity window has likely passed anyway.

The worker always empties the authentic room first, so queued junk never delays a command.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

A = TypeVar("A")
R = TypeVar("R")

AUTHENTIC_ROOM = 64  # > 0.5 s of commands at 100 Hz: only a stalled worker fills it
JUNK_ROOM = 256  # enough to report a burst's reasons; beyond that only the count matters


class Inbox(Generic[A, R]):
    """Two bounded FIFO rooms, one for authentic items and one for rejections."""

    def __init__(self, authentic_room: int = AUTHENTIC_ROOM, junk_room: int = JUNK_ROOM) -> None:
        self._authentic: deque[A] = deque()
        self._junk: deque[R] = deque()
        self._authentic_room = authentic_room
        self._junk_room = junk_room
        self._ready = threading.Condition()
        self.dropped_authentic = 0
        self.dropped_junk = 0

    def put_authentic(self, item: A) -> None:
        """Queue an authentic item; the oldest one goes when the room is full."""
        with self._ready:
            if len(self._authentic) >= self._authentic_room:
                self._authentic.popleft()
                self.dropped_authentic += 1
            self._authentic.append(item)
            self._ready.notify()

    def put_junk(self, item: R) -> None:
        """Queue a rejection; dropped (and counted) when its room is full."""
        with self._ready:
            if len(self._junk) >= self._junk_room:
                self.dropped_junk += 1
                return
            self._junk.append(item)
            self._ready.notify()

    def get(self, timeout: float) -> A | R | None:
        """The next item, authentic ones first; None after `timeout` seconds with none."""
        with self._ready:
            if not (self._authentic or self._junk):
                self._ready.wait(timeout)
            if self._authentic:
                return self._authentic.popleft()
            if self._junk:
                return self._junk.popleft()
            return None
