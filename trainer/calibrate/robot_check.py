"""Is the capture's robot the bundle's? Its size measured from the posed silhouettes (the
visual hull) against the bundle's footprint and height; where the capture's scale is the
robot's length, that stated length against the bundle's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nerfoot.errors import InputError
from nerfoot.geometry import Footprint
from nerfoot.geometry.types import Mat4
from trainer.poses.anchor import extent_along, hull_points
from trainer.poses.photometric import spin_model_of
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.spin import SpinModel

SIZE_TOLERANCE_REL = 0.3
"""Largest relative difference between a size measured in the capture and the bundle's
robot's. The visual hull of one spin seen from above, with estimated masks, is not the
robot: on simulated Husky captures (docs/calibrate.md) it came out 9-15 % short (thin
bumpers carved away), 4-12 % wide and 14-22 % tall (a camera looking down sees the top
only through grazing rays); a robot that differs by more than 30 % in one dimension is
taken for another robot (the 0.18 m robot of issue 31 is 54 % lower than the Husky). A
robot within 30 % of the bundle's in every dimension passes: the check is against a
wrong capture, not a proof of identity."""
HEIGHT_PERCENTILE = 99.5
"""The hull's top: a high percentile of its voxel heights, not the maximum (a stray voxel)."""


@dataclass(frozen=True)
class RobotSize:
    """A robot's size along its own axes: length (x), width (y) and height, metres."""

    length_m: float
    width_m: float
    height_m: float

    @classmethod
    def of_footprint(cls, footprint: Footprint, height_m: float) -> RobotSize:
        """The size of a footprint polygon extruded to `height_m`."""
        lo, hi = footprint.points.min(axis=0), footprint.points.max(axis=0)
        return cls(float(hi[0] - lo[0]), float(hi[1] - lo[1]), height_m)

    def to_json(self) -> dict[str, float]:
        """Rounded to the millimetre, for --json."""
        return {k: round(v, 4) for k, v in vars(self).items()}


def posed_model(poses: dict[int, Mat4]) -> SpinModel:
    """The spin model of stage poses' `poses.json` (one camera over the floor, a heading
    per frame)."""
    frames = sorted(poses)
    return spin_model_of(np.stack([poses[f] for f in frames]), frames)


def measured_size(model: SpinModel, sil: Silhouettes, views: list[int]) -> RobotSize:
    """The visual hull's extent along the robot's x and y and its height, metres."""
    points = hull_points(model, sil, views)
    if len(points) == 0:
        raise ValueError("the posed silhouettes have no common visual hull")
    return RobotSize(
        extent_along(points, 0.0),
        extent_along(points, np.pi / 2),
        float(np.percentile(points[:, 2], HEIGHT_PERCENTILE)),
    )


def relative_gap(measured: float, expected: float) -> float:
    """|measured - expected| / expected."""
    return abs(measured - expected) / expected


def check_same_robot(
    capture: Path, measured: RobotSize, expected: RobotSize, stated_length_m: float | None
) -> dict[str, float]:
    """The relative gaps of length, width and height; the length is the capture's stated
    one where it gives the scale that way (the hull's is then that by construction).
    InputError naming the capture and the worst gap when one exceeds SIZE_TOLERANCE_REL."""
    length = stated_length_m if stated_length_m is not None else measured.length_m
    sizes = {
        "length": (length, expected.length_m),
        "width": (measured.width_m, expected.width_m),
        "height": (measured.height_m, expected.height_m),
    }
    gaps = {k: relative_gap(got, want) for k, (got, want) in sizes.items()}
    worst = max(gaps, key=lambda k: gaps[k])
    if gaps[worst] > SIZE_TOLERANCE_REL:
        got, want = sizes[worst]
        raise InputError(
            f"another robot? its {worst} is {got:.3f} m, the bundle's robot's {want:.3f} m "
            f"({100 * gaps[worst]:.0f} % > {100 * SIZE_TOLERANCE_REL:.0f} %)",
            path=capture,
        )
    return {k: round(v, 4) for k, v in gaps.items()}
