"""A camera file, `camera.json`: `{"camera": {...capture.json camera object...},
"calibration": {...}}`, as `nerfoot lens calibrate` writes it; and the pinhole guess from a
horizontal field of view where there is no such file."""

from __future__ import annotations

import math
from pathlib import Path

from nerfoot.errors import InputError
from nerfoot.formats.capture import parse_camera, read_json
from nerfoot.geometry import Camera


def load_camera_json(path: str | Path) -> Camera:
    """The camera of a camera file; InputError names the file and the field at fault."""
    path = Path(path)
    obj = read_json(path)
    if not isinstance(obj, dict) or "camera" not in obj:
        raise InputError("must be a JSON object with a 'camera' object", path=path, field="camera")
    return parse_camera(obj["camera"], path, "camera")


def pinhole_from_hfov(width: int, height: int, hfov_deg: float) -> Camera:
    """A distortion-free camera of square pixels whose image spans `hfov_deg` horizontally,
    its principal point at the image centre (pixel centres at integers, SPEC)."""
    if not 0.0 < hfov_deg < 180.0:
        raise InputError(f"{hfov_deg:g} is not between 0 and 180 degrees", field="--hfov")
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return Camera(
        width=width, height=height, fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0
    )
