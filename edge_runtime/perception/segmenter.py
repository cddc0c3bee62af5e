"""The footprint segmenter: the bundle's ONNX model in onnxruntime, warmed up before use.

Pre- and post-processing follow SPEC exactly: resize to the model input (no letterbox),
channel order, [0, 1] scaling, per-channel mean/std; logits resized bilinearly to the
camera image and thresholded at `sigmoid(logit) > threshold`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle, Precision

log = logging.getLogger(__name__)


def open_session(model: Path | bytes, threads: int = 2) -> Any:
    """An onnxruntime CPU session as a gateway runs it: `threads` intra-op threads, fully
    optimised, sequential, and no busy-waiting between runs (with several cameras' sessions
    on 2 cores, spinning idle pools stole the cores from the session with work: measured 10x).
    `model` is an ONNX file or its bytes (the gateway passes the bytes it verified).
    """
    import onnxruntime as ort  # noqa: PLC0415  (heavy; the CLI registers without it)

    options = ort.SessionOptions()
    options.log_severity_level = 3
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    source = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(source, sess_options=options, providers=["CPUExecutionProvider"])


def model_input(
    image: npt.NDArray[np.uint8],
    size: tuple[int, int],
    mean: npt.ArrayLike,
    std: npt.ArrayLike,
    swap_channels: bool,
) -> npt.NDArray[np.float32]:
    """SPEC pre-processing: resize to `size` (w, h; no letterbox), swap R and B when the
    image's order is not the model's, scale to [0, 1], `(x - mean) / std`, NCHW [1, 3, h, w]."""
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    if swap_channels:
        small = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
    m = np.asarray(mean, np.float32).reshape(1, 1, 3)
    inv_std = 1.0 / np.asarray(std, np.float32).reshape(1, 1, 3)
    x = (small.astype(np.float32) * np.float32(1.0 / 255.0) - m) * inv_std
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


def logit(p: float) -> float:
    """The logit whose sigmoid is `p`: `sigmoid(x) > p` is `x > logit(p)`."""
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class Segmentation:
    """One frame's model output. The logits stay at the model's resolution; `roi` resizes
    a window of them to camera pixels (SPEC's bilinear resize, computed only where a
    component was found, which is most of the saving on a 640x480 stream)."""

    logits: npt.NDArray[np.float32]
    """(h, w) footprint logits at the model's output resolution"""
    image_size: tuple[int, int]
    """(width, height) of the camera image"""
    logit_threshold: float
    """`logit(model.threshold)`: a pixel is footprint when its logit is above"""
    heading: float
    """SPEC heading (radians) relative to the camera"""
    seconds: float
    """inference wall time (pre-processing included)"""

    def roi(self, u0: int, v0: int, u1: int, v1: int) -> npt.NDArray[np.float32]:
        """Logits resized to camera pixels [v0:v1, u0:u1] (as `cv2.resize` INTER_LINEAR
        would give them: pixel centres aligned, borders replicated)."""
        h, w = self.logits.shape
        sx, sy = w / self.image_size[0], h / self.image_size[1]
        M = np.array([[sx, 0.0, (u0 + 0.5) * sx - 0.5], [0.0, sy, (v0 + 0.5) * sy - 0.5]])
        out = cv2.warpAffine(
            self.logits,
            M,
            (u1 - u0, v1 - v0),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        return np.asarray(out, dtype=np.float32)

    def full_mask(self) -> npt.NDArray[np.bool_]:
        """The thresholded mask over the whole camera image."""
        w, h = self.image_size
        return self.roi(0, 0, w, h) > self.logit_threshold


class Segmenter:
    """An onnxruntime session on one of the bundle's models, built from the bytes the
    bundle hashed (the file is not opened again: a swap after the check cannot run)."""

    def __init__(self, bundle: Bundle, precision: Precision = "int8", threads: int = 2) -> None:
        path = bundle.model_path(precision)
        try:
            self._session = open_session(bundle.model_bytes(precision), threads)
        except InputError:
            raise
        except Exception as exc:  # onnxruntime's errors are untyped
            raise InputError(f"onnxruntime cannot load the model ({exc})", path=path) from None
        spec = bundle.spec.model
        self._input_name = self._session.get_inputs()[0].name
        self._outputs = [spec.outputs.footprint_logits, spec.outputs.heading]
        self._size = (spec.input.width, spec.input.height)
        self._swap = spec.input.order == "RGB"  # camera images are BGR
        self._mean = spec.input.mean
        self._std = spec.input.std
        self._logit_threshold = logit(spec.threshold)
        self.precision = precision
        self.ready = False

    def warm_up(self, runs: int = 3) -> None:
        """Run the model a few times so the first real frame is not slow (then `ready`)."""
        w, h = self._size
        blank = np.zeros((h, w, 3), np.uint8)
        for _ in range(runs):
            self.infer(blank)
        self.ready = True
        log.info("segmenter (%s) warmed up", self.precision)

    def infer(self, image: npt.NDArray[np.uint8]) -> Segmentation:
        """Segment one BGR camera image."""
        t0 = time.perf_counter()
        x = model_input(image, self._size, self._mean, self._std, self._swap)
        logits, heading = self._session.run(self._outputs, {self._input_name: x})
        h, w = image.shape[:2]
        cos_h, sin_h = float(heading[0, 0]), float(heading[0, 1])
        return Segmentation(
            logits=np.ascontiguousarray(logits[0, 0], dtype=np.float32),
            image_size=(w, h),
            logit_threshold=self._logit_threshold,
            heading=math.atan2(sin_h, cos_h),
            seconds=time.perf_counter() - t0,
        )
