"""The frames of a calibration recording: a folder of images, a video file, a stream or a
camera device, sampled at a steady rate of the recording's own clock.

Streams, files and devices are read through the gateway's own source
(`trainer.capture.stream`), so a camera the gateway reads can be calibrated.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from edge_runtime.sources.reader import stream_reading
from nerfoot.errors import InputError
from trainer.capture.stream import open_stream

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
OPEN_TIMEOUT_S = 10.0
"""How long a stream may take to open (an RTSP camera answers within a few seconds)."""
READ_TIMEOUT_S = 5.0
"""How long a stream may go without a frame before the recording counts as ended."""


def read_frames(
    source: str, sample_hz: float, max_frames: int | None = None
) -> Iterator[tuple[int, Image]]:
    """`(index, BGR image)` of the recording, about `sample_hz` frames a second of it (every
    image of a folder), until its end or `max_frames` frames read."""
    if Path(source).is_dir():
        yield from _folder(Path(source), max_frames)
        return
    stream = open_stream(source, open_timeout_s=OPEN_TIMEOUT_S, read_timeout_s=READ_TIMEOUT_S)
    try:
        if stream.live and max_frames is None:
            raise InputError("a live stream never ends: give --max-frames", field="--max-frames")
        started = time.monotonic()
        period = 1.0 / sample_hz
        due: float | None = None
        previous = 0.0
        index = 0
        while max_frames is None or index < max_frames:
            image = stream.read()
            if image is None:
                break
            # the recording's clock: the stream's own time, else the arrival time
            ms = stream_reading(stream.stream_ms())
            t = ms / 1000.0 if ms is not None else time.monotonic() - started
            slack = (t - previous) / 2.0  # half a frame: the frame nearest each due time
            previous = t
            if due is None or t + slack >= due:
                due = (t if due is None else due) + period
                while due <= t + slack:  # frames lost: back onto the grid
                    due += period
                yield index, image
            index += 1
    finally:
        stream.close()


def _folder(root: Path, max_frames: int | None) -> Iterator[tuple[int, Image]]:
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)})", path=root, field="SOURCE")
    for index, path in enumerate(files[:max_frames]):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError("cannot read image", path=path)
        yield index, np.asarray(image, dtype=np.uint8)
