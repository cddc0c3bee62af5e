"""One camera's pipeline: reader thread, segmentation and pose fit (run off the loop).

`perceive` runs on the camera's worker thread; everything it returns is immutable, and the
latest result is kept for the live view and /status. Where the bundle has a crop model,
each robot with a confirmed track is segmented in a window around its predicted pose, at
the camera's resolution (`edge_runtime.perception.crops`); the full-frame model finds
robots that have no such track, and checks every `crops.full_frame_every` frames.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from edge_runtime.config import CameraConfig, CropsConfig
from edge_runtime.loaded import CameraModel
from edge_runtime.perception.crops import tracked_window
from edge_runtime.perception.pose import Observation
from edge_runtime.perception.segmenter import Segmentation, Segmenter
from edge_runtime.perception.tracker import Tracker
from edge_runtime.planner import PlanResult
from edge_runtime.sources.base import Frame
from edge_runtime.sources.reader import CameraReader
from nerfoot.geometry.window import Window


@dataclass(frozen=True)
class Perception:
    """What one frame showed."""

    frame: Frame
    segmentations: tuple[Segmentation, ...]
    """the full frame's, or each tracked robot's window's"""
    observations: list[Observation]
    done_t: float

    @property
    def inference_s(self) -> float:
        """Seconds the models took on this frame, all windows together."""
        return sum(s.seconds for s in self.segmentations)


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
    crops: CropsConfig = field(default_factory=CropsConfig)
    cropped: int = 0
    """frames segmented in crop windows (the others: full frames)"""
    _fps_t: list[float] = field(default_factory=list)
    _since_full: int = 0
    """frames since the full-frame model last ran"""

    def perceive(
        self, segmenter: Segmenter, frame: Frame, hints: Mapping[str, float | None]
    ) -> Perception:
        """Segment a frame and fit up to one footprint per watched robot (worker thread)."""
        windows = self._windows(segmenter, frame)
        if windows is None:
            self._since_full = 0
            seg = segmenter.infer(frame.image)
            obs = self.model.fitter.observe(
                seg,
                frame.t,
                max_robots=len(self.trackers),
                yaw_hints=[hints.get(r) for r in self.trackers] if len(self.trackers) > 1 else None,
            )
            return Perception(frame, (seg,), obs, time.monotonic())
        self._since_full += 1
        self.cropped += 1
        segs, found = [], []
        for rid, window in windows.items():
            seg = segmenter.infer_window(frame.image, window)
            segs.append(seg)
            found += self.model.fitter.observe(seg, frame.t, yaw_hints=[hints.get(rid)])
        return Perception(frame, tuple(segs), found, time.monotonic())

    def _windows(self, segmenter: Segmenter, frame: Frame) -> dict[str, Window] | None:
        """Each robot's crop window, or None for a full frame: no crop model, crops off, a
        robot without a confirmed track (or whose prism leaves the camera), or time for
        the periodic check."""
        rule = segmenter.roi
        if rule is None or not self.crops.enabled:
            return None
        if self._since_full + 1 >= self.crops.full_frame_every:
            return None
        height, width = frame.image.shape[:2]
        camera = self.model.fitter.for_size(width, height)
        windows = {}
        for rid, tracker in self.trackers.items():
            window = tracked_window(
                tracker,
                frame.t,
                camera=camera,
                T_cam_floor=self.model.calibration.T_cam_floor,
                corners=self.model.prism,
                rule=rule,
                slack_m=self.crops.slack_m,
                slack_s=self.crops.slack_s,
            )
            if window is None:
                return None
            windows[rid] = window
        return windows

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
