"""A camera stream opened as the gateway opens it, for tools that watch no floor.

`nerfoot record` and `nerfoot lens calibrate` read the same sources as `nerfoot edge run`
(files, RTSP/HTTP URLs, /dev/videoN) through the gateway's own `opencv` backend, with its
open and read timeouts, so a camera the gateway can read can be recorded and calibrated.
"""

from __future__ import annotations

from edge_runtime.config import CameraConfig, FloorConfig
from edge_runtime.sources.base import CameraSource, SourceError, create_source
from nerfoot.errors import InputError

_TOKEN_FLOOR = FloorConfig(polygons=[[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]])
"""These tools watch no floor: the camera config's floor, calibration and robot are
placeholders the `opencv` backend never reads."""


def open_stream(source: str, *, open_timeout_s: float, read_timeout_s: float) -> CameraSource:
    """The gateway's `opencv` source for `source`, opened; InputError names SOURCE when it
    cannot be opened."""
    config = CameraConfig(
        source=source,
        calibration="capture",
        floor=_TOKEN_FLOOR,
        robots=["capture"],
        open_timeout_s=open_timeout_s,
        read_timeout_s=read_timeout_s,
    )
    stream = create_source(config)
    try:
        stream.open()
    except SourceError as exc:
        raise InputError(str(exc), path=source, field="SOURCE") from None
    return stream
