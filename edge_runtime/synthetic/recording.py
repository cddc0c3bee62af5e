"""Recorded camera streams for the benchmark: rendered frames written as a video file at a
camera's resolution and codec, so the bench decodes what a gateway decodes on site.

MJPEG goes through OpenCV's writer. H.264 goes through PyAV (`av`, the `bench` extra):
the FFmpeg that opencv-python-headless bundles decodes H.264 but has no H.264 encoder, and
PyAV's wheels carry libx264. Both are read back by OpenCV, as the gateway reads streams.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from edge_runtime.sources.base import Image
from nerfoot.errors import InputError

Codec = Literal["mjpeg", "h264"]
CODECS: tuple[Codec, ...] = ("mjpeg", "h264")
CCTV_BITS_PER_PIXEL = 0.13
"""H.264 bits per pixel and frame: a typical CCTV main stream, 4 Mbit/s at 1920x1080 and
15 fps (1.8 Mbit/s at 1280x720). Decoding costs what the stream carries."""
GRAIN_SIGMA = 2.0
"""Sensor noise left after a camera's denoiser, grey levels: without it the flat rendered
picture encodes to a few kbit/s and decodes for next to nothing."""


def recording_path(folder: Path, codec: Codec) -> Path:
    """Where a recording of `codec` goes in `folder` (its container's suffix)."""
    return folder / ("recorded.avi" if codec == "mjpeg" else "recorded.mp4")


def write_recording(
    path: Path, frames: Iterable[Image], fps: float, size: tuple[int, int], codec: Codec
) -> None:
    """Write BGR `frames`, each resized to `size` (width, height) with a camera's grain
    (`GRAIN_SIGMA`, seeded), as a `codec` video; H.264 at `CCTV_BITS_PER_PIXEL`."""
    width, height = size
    rng = np.random.default_rng(0)

    def grainy(frame: Image) -> Image:
        big = np.asarray(cv2.resize(frame, size, interpolation=cv2.INTER_LINEAR), np.float32)
        big += rng.normal(0.0, GRAIN_SIGMA, big.shape).astype(np.float32)
        return np.clip(big, 0, 255).astype(np.uint8)

    resized = (grainy(f) for f in frames)
    if codec == "mjpeg":
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, size)
        try:
            for frame in resized:
                writer.write(frame)
        finally:
            writer.release()
        return
    try:
        import av  # noqa: PLC0415
    except ImportError:
        raise InputError(
            "an H.264 recording needs PyAV: pip install 'nerfoot[bench]'", field="--codec"
        ) from None
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=round(fps))
        stream.width, stream.height = width, height
        stream.pix_fmt = "yuv420p"
        rate = round(CCTV_BITS_PER_PIXEL * width * height * fps)
        stream.bit_rate = rate
        # a key frame a second, no B-frames, the rate held: what CCTV cameras stream
        stream.options = {
            "preset": "veryfast",
            "g": str(round(fps)),
            "bf": "0",
            "maxrate": str(rate),
            "bufsize": str(rate),
        }
        for frame in resized:
            pixels = np.ascontiguousarray(frame, dtype=np.uint8)
            picture = av.VideoFrame.from_ndarray(pixels, format="bgr24")
            container.mux(stream.encode(picture))
        container.mux(stream.encode())
