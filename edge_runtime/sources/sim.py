"""Simulated-world source: the pybullet `SimWorld` rendered live (pybullet imported lazily).

Options: `world` (the world TOML), `camera` (its camera name), `seed`. When the daemon
context holds a `poses` callable (robot id -> Pose2D), robots are moved there before
each render, so commands applied elsewhere show up in the images.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from edge_runtime.sources.base import CameraSource, Image, SourceError


class SimSource(CameraSource):
    """Renders one camera of a `nerfoot.sim.world.SimWorld`."""

    live = True

    def open(self) -> None:
        """Load the world (pybullet) once."""
        if getattr(self, "_world", None) is not None:
            return
        try:
            from nerfoot.sim.world import SimWorld  # noqa: PLC0415  (pybullet: sim extra only)
        except ImportError as exc:
            raise SourceError(f"sim source needs the sim extra: {exc}") from None
        opts = self.config.options
        self._world: Any = SimWorld.load(
            opts["world"], robots=opts.get("robots", {}), seed=int(opts.get("seed", 0))
        )
        self._camera = opts.get("camera", self.config.source.removeprefix("sim:"))
        self._poses: Callable[[], dict[str, Any]] | None = self.context.get("poses")

    def read(self) -> Image | None:
        """Render the camera with the robots at their current poses."""
        if self._poses is not None:
            for rid, pose in self._poses().items():
                self._world.set_robot_pose(rid, pose)
        image: Image = self._world.render(self._camera)
        return image

    def close(self) -> None:
        """The world stays loaded across reconnects."""
