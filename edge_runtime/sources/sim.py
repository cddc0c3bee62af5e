"""Simulated-world source: a camera of the pybullet `SimWorld`, rendered live.

Options: `world` (a world TOML; the shipped default when absent), `camera` (its camera
name; default the source string after `sim:`), `robots` ({name: robot model}), `seed`
(of the world and of the sensor noise), `noise` (read noise, grey levels, default 1: a
noiseless render of a still room repeats itself, which the reader refuses).
A daemon context may hold a shared `sim_world` (one world for all cameras) and a
`poses` callable (robot name -> world-frame Pose2D); robots are moved there before each
render, so commands applied elsewhere show in the images. pybullet is imported lazily.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from edge_runtime.sources.base import CameraSource, Image, SourceError
from edge_runtime.sources.noise import DEFAULT_SIGMA, ReadNoise


class SimSource(CameraSource):
    """Renders one camera of a `nerfoot.sim.world.SimWorld`."""

    live = True
    paced = True

    def open(self) -> None:
        """Find or load the world (once; it stays loaded across reconnects)."""
        if getattr(self, "_world", None) is not None:
            return
        opts = self.config.options
        self._camera = str(opts.get("camera", self.config.source.removeprefix("sim:")))
        self._poses: Callable[[], dict[str, Any]] | None = self.context.get("poses")
        world = self.context.get("sim_world")
        if world is None:
            try:
                from nerfoot.sim.world import SimWorld  # noqa: PLC0415  (sim extra only)
            except ImportError as exc:
                raise SourceError(f"sim source needs the sim extra (pybullet): {exc}") from None
            world = SimWorld.load(
                opts.get("world"), robots=opts.get("robots", {}), seed=int(opts.get("seed", 0))
            )
            self._owned = True
        if self._camera not in world.cameras:
            raise SourceError(f"sim world has no camera {self._camera!r}")
        self._world: Any = world
        self._noise = ReadNoise(float(opts.get("noise", DEFAULT_SIGMA)), int(opts.get("seed", 0)))

    def read(self) -> Image | None:
        """Render the camera with the robots at their current poses, with sensor noise."""
        if self._poses is not None:
            for name, pose in self._poses().items():
                self._world.set_robot_pose(name, pose)
        return self._noise.apply(np.asarray(self._world.render(self._camera), dtype=np.uint8))

    def close(self) -> None:
        """Release a world this source loaded itself (only at daemon shutdown)."""
        if getattr(self, "_owned", False) and getattr(self, "_world", None) is not None:
            self._world.close()
            self._world = None
