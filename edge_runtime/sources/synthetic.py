"""Synthetic live source: renders the robots of a `SyntheticWorld` (closed-loop tests, bench).

The world comes from the daemon's context (`context["world"]`), so the same kinematic
robots that apply the received commands are the ones the camera sees.
"""

from __future__ import annotations

from typing import Any

from edge_runtime.sources.base import CameraSource, Image, SourceError


class SyntheticSource(CameraSource):
    """Renders `context["world"].render(camera_name)`; `options.camera` names the view."""

    live = True

    def open(self) -> None:
        """Find the world in the context."""
        world: Any = self.context.get("world")
        if world is None:
            raise SourceError("synthetic source needs a world in the daemon context")
        self._world = world
        self._name = str(self.config.options.get("camera", self.config.source))

    def read(self) -> Image | None:
        """The world as this camera sees it now."""
        image: Image = self._world.render(self._name)
        return image

    def close(self) -> None:
        """Nothing to release."""
