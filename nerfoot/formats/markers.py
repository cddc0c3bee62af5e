"""The marker layout `nerfoot-markers/1`: ArUco markers lying on the floor at known site
positions, for `nerfoot site register --markers` (docs/site.md).

```toml
format = "nerfoot-markers/1"
dictionary = "4x4_50"

[markers]
0 = {x = 1.0, y = 0.5, yaw_deg = 0.0, side_m = 0.3}
7 = {x = -0.8, y = 1.6, yaw_deg = 90.0, side_m = 0.3}
```

A marker's frame: its centre at (x, y) of the site frame, x axis along its top edge (from
its top-left corner to its top-right as printed, yaw degrees counter-clockwise from the
site's x), y axis from its bottom edge to its top, printed side up. `side_m` is the black
square's side, the quiet white border outside it not included.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from nerfoot.errors import InputError
from nerfoot.formats.tomlfile import load_toml_model
from nerfoot.geometry import Pose2D
from nerfoot.geometry.types import Points2

FORMAT = "nerfoot-markers/1"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Marker(_Strict):
    """One marker on the floor."""

    x: float = Field(description="the marker's centre in the site frame, x, metres")
    y: float = Field(description="the marker's centre in the site frame, y, metres")
    yaw_deg: float = Field(
        default=0.0,
        ge=-360.0,
        le=360.0,
        description="its top edge's direction, degrees counter-clockwise from site x",
    )
    side_m: float = Field(gt=0, description="side of the black square, metres")

    def corners(self) -> Points2:
        """Its four corners in the site frame (4, 2), in ArUco's order: top-left,
        top-right, bottom-right, bottom-left as printed."""
        h = self.side_m / 2.0
        local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
        return Pose2D(self.x, self.y, math.radians(self.yaw_deg)).apply(local)


class MarkerLayout(_Strict):
    """Where the markers of a site lie."""

    format: Literal["nerfoot-markers/1"] = Field(description=f"always {FORMAT!r}")
    dictionary: str = Field(
        default="4x4_50",
        description="OpenCV's predefined ArUco dictionary (cv2.aruco.DICT_<NAME>), "
        "e.g. 4x4_50, 5x5_100, 6x6_250",
    )
    markers: dict[int, Marker] = Field(min_length=1, description="marker id -> where it lies")

    @field_validator("dictionary")
    @classmethod
    def _known(cls, name: str) -> str:
        if not hasattr(cv2.aruco, f"DICT_{name.upper()}"):
            raise ValueError(f"OpenCV has no ArUco dictionary DICT_{name.upper()}")
        return name

    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        """The OpenCV dictionary the markers are drawn from."""
        return cv2.aruco.getPredefinedDictionary(
            getattr(cv2.aruco, f"DICT_{self.dictionary.upper()}")
        )


def load_markers(path: str | Path) -> MarkerLayout:
    """A validated marker layout; InputError naming the file and the field at fault."""
    layout = load_toml_model(path, FORMAT, MarkerLayout)
    size = layout.aruco_dictionary().bytesList.shape[0]
    for marker_id in layout.markers:
        if not 0 <= marker_id < size:
            raise InputError(
                f"not in {layout.dictionary} (ids 0 to {size - 1})",
                path=path,
                field=f"markers.{marker_id}",
            )
    return layout
