"""People walking through a simulated capture: the occluders a real spin capture meets.

A walker is a person-sized stack of boxes (legs, torso, head: 0.45 m wide, 1.7 m tall, in
clothing colours; no meshes to download) that crosses the camera's view on a straight line
across the line of sight, at walking pace, during part of the clip. Even-numbered walkers
cross near the robot (in front of it or just behind it), odd-numbered ones far behind it.
Everything is drawn from the generator the caller gives, so a capture stays deterministic
and one without walkers draws nothing from it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Pose2D

log = logging.getLogger(__name__)

WALKER_LABEL = -2
"""Walkers' pixels in a rendered segmentation buffer (robots hold their body ids, the
room -1)."""
WIDTH_M = 0.45
"""Shoulder width of a walker."""
DEPTH_M = 0.25
"""Front-to-back depth of a walker's torso."""
LEG_M, TORSO_M, HEAD_M = 0.85, 0.6, 0.25
"""Heights of legs, torso and head: 1.7 m in all."""
HEIGHT_M = LEG_M + TORSO_M + HEAD_M
SPEED_MPS = (1.0, 1.5)
"""Walking pace range."""
NEAR_DEPTH = ((0.5, 0.85), (1.15, 1.35))
"""Where near walkers cross, as a share of the camera's distance to the spin spot: in
front of the robot or just behind it (never through it)."""
FAR_BEHIND_M = (1.5, 3.0)
"""How far behind the spin spot far walkers cross."""
OUTSIDE_VIEW_M = 1.0
"""Walkers start and end this far beyond the edge of the view, so they walk in and out."""
CLOTHES = (
    (0.15, 0.2, 0.45),
    (0.55, 0.1, 0.12),
    (0.1, 0.35, 0.2),
    (0.85, 0.85, 0.8),
    (0.1, 0.1, 0.12),
    (0.6, 0.45, 0.25),
    (0.3, 0.5, 0.75),
    (0.75, 0.55, 0.1),
)
"""Shirt and trouser colours (RGB, 0..1)."""
SKIN = ((0.95, 0.8, 0.68), (0.8, 0.6, 0.45), (0.55, 0.38, 0.26), (0.35, 0.24, 0.17))
"""Face colours (RGB, 0..1)."""

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Walk:
    """One walker's look and path: from `start` to `end` (world frame, metres) over
    frames `first` to `last` (inclusive), at constant speed."""

    shirt: RGB
    trousers: RGB
    skin: RGB
    start: tuple[float, float]
    end: tuple[float, float]
    first: int
    last: int

    def pose(self, frame: int) -> Pose2D | None:
        """Where the walker stands at `frame`, facing its way; None outside its walk."""
        if not self.first <= frame <= self.last:
            return None
        t = (frame - self.first) / max(self.last - self.first, 1)
        (x0, y0), (x1, y1) = self.start, self.end
        heading = math.atan2(y1 - y0, x1 - x0)
        return Pose2D(x0 + t * (x1 - x0), y0 + t * (y1 - y0), heading)

    def boxes(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float], RGB]]:
        """(centre, half extents, colour) of its boxes, its own frame (x its heading)."""
        d, w = DEPTH_M / 2, WIDTH_M / 2
        return [
            ((0.0, 0.0, LEG_M / 2), (d * 0.8, w * 0.8, LEG_M / 2), self.trousers),
            ((0.0, 0.0, LEG_M + TORSO_M / 2), (d, w, TORSO_M / 2), self.shirt),
            ((0.0, 0.0, HEIGHT_M - HEAD_M / 2), (0.1, 0.09, HEAD_M / 2), self.skin),
        ]


def pick(rng: np.random.Generator, palette: tuple[RGB, ...]) -> RGB:
    """One colour of `palette` (a walker's shirt, trousers or skin)."""
    return palette[int(rng.integers(len(palette)))]


def plan_walks(
    rng: np.random.Generator,
    count: int,
    *,
    frames: int,
    fps: float,
    camera_xy: npt.ArrayLike,
    spot_xy: npt.ArrayLike,
    hfov_deg: float,
) -> list[Walk]:
    """`count` walks across a camera's view during parts of a clip of `frames` frames."""
    cam = np.asarray(camera_xy, dtype=np.float64)
    spot = np.asarray(spot_xy, dtype=np.float64)
    distance = float(np.linalg.norm(spot - cam))
    ahead = (spot - cam) / distance
    side = np.array([-ahead[1], ahead[0]])
    walks = []
    for k in range(count):
        if k % 2 == 0:
            lo, hi = NEAR_DEPTH[int(rng.integers(2))]
            depth = distance * float(rng.uniform(lo, hi))
        else:
            depth = distance + float(rng.uniform(*FAR_BEHIND_M))
        half = depth * math.tan(math.radians(hfov_deg) / 2.0) + OUTSIDE_VIEW_M
        sign = 1.0 if rng.random() < 0.5 else -1.0
        centre = cam + depth * ahead
        start, end = centre - sign * half * side, centre + sign * half * side
        duration = max(1, round(2.0 * half / float(rng.uniform(*SPEED_MPS)) * fps))
        first = int(rng.integers(-duration // 3, max(frames - 2 * duration // 3, 1)))
        walks.append(
            Walk(
                shirt=pick(rng, CLOTHES),
                trousers=pick(rng, CLOTHES),
                skin=pick(rng, SKIN),
                start=(float(start[0]), float(start[1])),
                end=(float(end[0]), float(end[1])),
                first=first,
                last=first + duration,
            )
        )
        log.debug(
            "walker %d: %.1f m from the camera, frames %d-%d", k, depth, first, first + duration
        )
    return walks
