"""The camera file `nerfoot-camera/1`: one camera's intrinsics, as `nerfoot lens calibrate`
writes them and `nerfoot record --camera` reads them.

```json
{"format": "nerfoot-camera/1",
 "camera": {...exactly capture.json's `camera` object...},
 "calibration": {...how it was obtained: rms_px, views, coverage, or the hfov fallback...}}
```

The `camera` object is the one capture.json takes, so a recording copies it verbatim; the
`calibration` report is for people and is never needed to use the camera.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from nerfoot.atomic import write_json
from nerfoot.formats.capture import parse_camera, parse_format_json
from nerfoot.geometry import Camera

log = logging.getLogger(__name__)

FORMAT = "nerfoot-camera/1"


class _CameraFileModel(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format: str = Field(description=f"always {FORMAT!r}")
    camera: dict[str, Any] = Field(description="capture.json's `camera` object")
    calibration: dict[str, Any] | None = Field(
        default=None, description="how the camera was obtained (figures for people)"
    )


def load_camera_json(path: str | Path) -> Camera:
    """The camera of a `nerfoot-camera/1` file, validated as capture.json's `camera` is;
    InputError names the file and the field at fault."""
    path = Path(path)
    model = parse_format_json(path, FORMAT, _CameraFileModel)
    return parse_camera(model.camera, path, "camera")


def write_camera_json(
    path: str | Path, camera: Camera, calibration: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Write `camera` (and how it was obtained) as a `nerfoot-camera/1` file, atomically;
    returns the object written."""
    obj: dict[str, Any] = {"format": FORMAT, "camera": camera.to_dict()}
    if calibration is not None:
        obj["calibration"] = calibration
    write_json(path, obj)
    log.debug("wrote camera %s", path)
    return obj
