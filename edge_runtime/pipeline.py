"""One camera's pipeline: reader thread, segmentation and pose fit (run off the loop).

`perceive` runs on the camera's worker thread; everything it returns is immutable, and the
latest result is kept for the live view and /status.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from edge_runtime.config import CameraConfig
from edge_runtime.loaded import CameraModel
from edge_runtime.perception.pose import Observation
from edge_runtime.perception.segmenter import Segmentation, Segmenter
from edge_runtime.perception.tracker import Tracker
from edge_runtime.planner import PlanResult
from edge_runtime.sources.base import Frame
from edge_runtime.sources.reader import CameraReader


@dataclass(frozen=True)
class Perception:
    """What one frame showed."""

    frame: Frame
    segmentation: Segmentation
    observations: list[Observation]
    done_t: float


@dataclass
class CameraPipeline:
    """A camera's reader, what it takes from the bundle (calibration, fitter, floor: one
    `model`, swapped whole on a reload) and per-robot trackers."""

    name: str
    config: CameraConfig
    reader: CameraReader
    model: CameraModel
    trackers: dict[str, Tracker]
    pool: ThreadPoolExecutor
    latest: Perception | None = None
    plans: dict[str, PlanResult | None] = field(default_factory=dict)
    """robot id -> the planner's latest result from this camera (for the live view)"""
    busy_since: float | None = None
    """when the frame now being processed (inference, fit, plan, send) was taken"""
    _fps_t: list[float] = field(default_factory=list)

    def perceive(
        self, segmenter: Segmenter, frame: Frame, hints: Mapping[str, float | None]
    ) -> Perception:
        """Segment a frame and fit up to one footprint per watched robot (worker thread)."""
        seg = segmenter.infer(frame.image)
        obs = self.model.fitter.observe(
            seg,
            frame.t,
            max_robots=len(self.trackers),
            yaw_hints=[hints.get(r) for r in self.trackers] if len(self.trackers) > 1 else None,
        )
        return Perception(frame, seg, obs, time.monotonic())

    def assign(self, perception: Perception) -> dict[str, Observation]:
        """Match observations to this camera's robots: nearest live track first, then
        robots without a track in config order."""
        now = perception.frame.t
        free = list(perception.observations)
        out: dict[str, Observation] = {}
        for rid, tracker in self.trackers.items():
            if tracker.alive(now) and tracker.track is not None and free:
                pred = tracker.track.predict(now)
                best = min(free, key=lambda o: (o.pose.x - pred.x) ** 2 + (o.pose.y - pred.y) ** 2)
                out[rid] = best
                free.remove(best)
        for rid, tracker in self.trackers.items():
            if rid not in out and free and not tracker.alive(now):
                out[rid] = free.pop(0)
        return out

    def fps(self, now: float, window_s: float = 2.0) -> float:
        """Processed frames per second over the last `window_s`."""
        self._fps_t = [t for t in self._fps_t if now - t <= window_s]
        return len(self._fps_t) / window_s

    def count_frame(self, t: float) -> None:
        """Record one processed frame (for `fps`)."""
        self._fps_t.append(t)
