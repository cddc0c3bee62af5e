"""A kinematic world for closed-loop tests, soak runs and the benchmark.

Unicycle robots move with the setpoints their robot-side `drivers.Receiver` applies;
cameras render them with `SyntheticScene`. Faults can be switched on to exercise the
safety supervisor: a frozen stream (reads block), a hidden robot, a faint one (a
low-confidence mask), frames the pipeline cannot process.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.geometry import Pose2D

FAINT_RGB = (200, 95, 95)
"""A robot colour the synthetic model is unsure about (logit near 0)."""


class SyntheticWorld:
    """Robots (poses in the shared floor frame of the scenes) and the cameras that see them."""

    def __init__(
        self,
        scenes: Mapping[str, SyntheticScene],
        poses: Mapping[str, Pose2D],
        visible: Mapping[str, set[str]] | None = None,
    ) -> None:
        self.scenes = dict(scenes)
        self.visible = {cam: set(visible[cam]) if visible else set(poses) for cam in scenes}
        self._poses = dict(poses)
        self._vel = dict.fromkeys(poses, (0.0, 0.0))
        self._t = dict.fromkeys(poses, time.monotonic())
        self._lock = threading.Lock()
        self.frozen = threading.Event()
        self.corrupt = threading.Event()
        """frames come out empty (a broken decoder): the pipeline fails on each of them"""
        self.hidden: set[str] = set()
        self.faint: set[str] = set()

    def apply(self, rid: str, v: float, w: float) -> None:
        """The robot's actuators take (v, w) from now on (a Receiver's output)."""
        with self._lock:
            self._advance(rid, time.monotonic())
            self._vel[rid] = (v, w)

    def _advance(self, rid: str, now: float) -> None:
        dt = now - self._t[rid]
        self._t[rid] = now
        v, w = self._vel[rid]
        p = self._poses[rid]
        if abs(w) < 1e-9:
            x, y = p.x + v * dt * math.cos(p.yaw), p.y + v * dt * math.sin(p.yaw)
        else:
            r = v / w
            yaw1 = p.yaw + w * dt
            x = p.x + r * (math.sin(yaw1) - math.sin(p.yaw))
            y = p.y - r * (math.cos(yaw1) - math.cos(p.yaw))
        self._poses[rid] = Pose2D(
            x, y, math.atan2(math.sin(p.yaw + w * dt), math.cos(p.yaw + w * dt))
        )

    def poses(self) -> dict[str, Pose2D]:
        """Every robot's pose now."""
        now = time.monotonic()
        with self._lock:
            for rid in self._poses:
                self._advance(rid, now)
            return dict(self._poses)

    def velocity(self, rid: str) -> tuple[float, float]:
        """The (v, w) a robot is applying."""
        with self._lock:
            return self._vel[rid]

    def render(self, camera: str) -> npt.NDArray[np.uint8]:
        """What `camera` sees now (blocks while `frozen`, like a stalled stream)."""
        while self.frozen.is_set():
            time.sleep(0.01)
        if self.corrupt.is_set():
            return np.zeros((0, 0, 3), np.uint8)
        poses = {rid: p for rid, p in self.poses().items() if rid in self.visible[camera]}
        scene = self.scenes[camera]
        shown = [p for rid, p in poses.items() if rid not in self.hidden and rid not in self.faint]
        image = scene.render(shown)
        for rid in self.faint & set(poses):
            scene.paint_robot(image, poses[rid], FAINT_RGB)
        return image
