"""The frames of a calibration recording: a folder of images, a video file, a stream or a
camera device, sampled at a steady rate.

The gateway's camera sources (edge_runtime.sources) take a whole gateway camera section
(floor, robots, bundle calibration), none of which a lens calibration has; this reader is
the part of them it needs: OpenCV's VideoCapture with open and read timeouts.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError

log = logging.getLogger(__name__)

Image = npt.NDArray[np.uint8]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
OPEN_TIMEOUT_S = 10.0
"""How long a stream may take to open (an RTSP camera answers within a few seconds)."""
READ_TIMEOUT_S = 5.0
"""How long a stream may go without a frame before the recording counts as ended."""


def is_live(source: str) -> bool:
    """Whether `source` is a stream or a device (it never ends by itself), not a file."""
    return "://" in source or source.startswith("/dev/") or source.isdigit()


def read_frames(
    source: str, sample_hz: float, max_frames: int | None = None
) -> Iterator[tuple[int, Image]]:
    """`(index, BGR image)` of the recording, about `sample_hz` frames a second of it (every
    image of a folder), until its end or `max_frames` frames read."""
    if Path(source).is_dir():
        yield from _folder(Path(source), max_frames)
        return
    if not is_live(source) and not Path(source).is_file():
        raise InputError("no such file, folder, stream or device", path=source, field="SOURCE")
    if is_live(source) and max_frames is None:
        raise InputError("a live stream never ends: give --max-frames", field="--max-frames")
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
        int(OPEN_TIMEOUT_S * 1000),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC,
        int(READ_TIMEOUT_S * 1000),
    ]
    cap = cv2.VideoCapture(int(source) if source.isdigit() else source, cv2.CAP_ANY, params)
    try:
        if not cap.isOpened():
            raise InputError("OpenCV cannot open it", path=source, field="SOURCE")
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        step = max(1, round(fps / sample_hz)) if fps > 0 else 1
        log.info("%s: %.1f fps, one frame in %d examined", source, fps, step)
        index = 0
        while max_frames is None or index < max_frames:
            if index % step:
                if not cap.grab():
                    break
            else:
                ok, image = cap.read()
                if not ok:
                    break
                yield index, np.asarray(image, dtype=np.uint8)
            index += 1
    finally:
        cap.release()


def _folder(root: Path, max_frames: int | None) -> Iterator[tuple[int, Image]]:
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)})", path=root, field="SOURCE")
    for index, path in enumerate(files[:max_frames]):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError("cannot read image", path=path)
        yield index, np.asarray(image, dtype=np.uint8)
