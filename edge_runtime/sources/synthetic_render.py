"""Synthetic live source: renders the robots of a `SyntheticWorld` (closed-loop tests, bench).

The world comes from the daemon's context (`context["world"]`), so the same kinematic
robots that apply the received commands are the ones the camera sees. Options: `camera`
(the view), `noise` (read noise, grey levels, default 1; 0 gives the bare render, which
the reader refuses as repeats while nothing moves), `seed` (of the noise, default 0).
"""

from __future__ import annotations

from typing import Any

from edge_runtime.sources.base import CameraSource, Image, SourceError
from edge_runtime.sources.noise import DEFAULT_SIGMA, ReadNoise


class SyntheticSource(CameraSource):
    """Renders `context["world"].render(camera_name)`; `options.camera` names the view."""

    live = True

    def open(self) -> None:
        """Find the world in the context."""
        world: Any = self.context.get("world")
        if world is None:
            raise SourceError("synthetic source needs a world in the daemon context")
        self._world = world
        opts = self.config.options
        self._name = str(opts.get("camera", self.config.source))
        self._noise = ReadNoise(float(opts.get("noise", DEFAULT_SIGMA)), int(opts.get("seed", 0)))

    def read(self) -> Image | None:
        """The world as this camera sees it now, with sensor noise."""
        image: Image = self._world.render(self._name)
        return self._noise.apply(image)

    def close(self) -> None:
        """Nothing to release."""
