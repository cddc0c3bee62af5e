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
from nerfoot.formats.bundle import Bundle, ModelSpec, Precision, RoiSpec
from nerfoot.geometry.window import Window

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
    """One model output over a frame, or over a window of it (the crop model). The logits
    stay at the model's resolution; `roi` resizes a window of them to camera pixels (SPEC's
    bilinear resize, computed only where a component was found, which is most of the
    saving on a 640x480 stream)."""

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
    window: Window | None = None
    """the camera image's window the logits cover (None: the whole image)"""

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(u0, v0, width, height), camera pixels, of what the logits cover."""
        if self.window is None:
            return 0.0, 0.0, float(self.image_size[0]), float(self.image_size[1])
        w = self.window
        return w.u0, w.v0, w.side, w.side

    def camera_box(self, x0: int, y0: int, x1: int, y1: int) -> tuple[int, int, int, int]:
        """A box of logit pixels (exclusive end) as camera pixels, grown by one logit pixel
        each way and clipped to the image and to what the logits cover."""
        h, w = self.logits.shape
        e0, f0, ew, eh = self.extent
        sx, sy = ew / w, eh / h
        width, height = self.image_size
        u0 = max(0, int(e0), int(e0 + (x0 - 1) * sx))
        v0 = max(0, int(f0), int(f0 + (y0 - 1) * sy))
        u1 = min(width, int(np.ceil(e0 + ew)), int(np.ceil(e0 + (x1 + 1) * sx)))
        v1 = min(height, int(np.ceil(f0 + eh)), int(np.ceil(f0 + (y1 + 1) * sy)))
        return u0, v0, u1, v1

    @property
    def camera_pixels_per_logit(self) -> float:
        """Camera pixels (area) one logit pixel covers."""
        h, w = self.logits.shape
        _, _, ew, eh = self.extent
        return float((ew / w) * (eh / h))

    def roi(self, u0: int, v0: int, u1: int, v1: int) -> npt.NDArray[np.float32]:
        """Logits resized to camera pixels [v0:v1, u0:u1] (as `cv2.resize` INTER_LINEAR
        would give them: pixel centres aligned, borders replicated); outside a window's
        logits, below every threshold."""
        h, w = self.logits.shape
        e0, f0, ew, eh = self.extent
        sx, sy = w / ew, h / eh
        M = np.array([[sx, 0.0, (u0 - e0 + 0.5) * sx - 0.5], [0.0, sy, (v0 - f0 + 0.5) * sy - 0.5]])
        logits = self.logits
        if self.window is not None:  # replicate the window's edge, then nothing beyond it
            edge = cv2.copyMakeBorder(logits, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
            logits = np.asarray(
                cv2.copyMakeBorder(edge, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=-1e4), np.float32
            )
            M[:, 2] += 2.0
        out = cv2.warpAffine(
            logits,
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


@dataclass(frozen=True)
class _Model:
    """One onnxruntime session and its input contract."""

    session: Any
    input_name: str
    outputs: list[str]
    size: tuple[int, int]
    swap: bool
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    logit_threshold: float

    @classmethod
    def open(cls, model: bytes, spec: ModelSpec | RoiSpec, threads: int, path: Path) -> _Model:
        try:
            session = open_session(model, threads)
        except InputError:
            raise
        except Exception as exc:  # onnxruntime's errors are untyped
            raise InputError(f"onnxruntime cannot load the model ({exc})", path=path) from None
        return cls(
            session=session,
            input_name=session.get_inputs()[0].name,
            outputs=[spec.outputs.footprint_logits, spec.outputs.heading],
            size=(spec.input.width, spec.input.height),
            swap=spec.input.order == "RGB",  # camera images are BGR
            mean=spec.input.mean,
            std=spec.input.std,
            logit_threshold=logit(spec.threshold),
        )

    def run(
        self, image: npt.NDArray[np.uint8], image_size: tuple[int, int], window: Window | None
    ) -> Segmentation:
        t0 = time.perf_counter()
        x = model_input(image, self.size, self.mean, self.std, self.swap)
        logits, heading = self.session.run(self.outputs, {self.input_name: x})
        cos_h, sin_h = float(heading[0, 0]), float(heading[0, 1])
        return Segmentation(
            logits=np.ascontiguousarray(logits[0, 0], dtype=np.float32),
            image_size=image_size,
            logit_threshold=self.logit_threshold,
            heading=math.atan2(sin_h, cos_h),
            seconds=time.perf_counter() - t0,
            window=window,
        )


class Segmenter:
    """onnxruntime sessions on the bundle's models (the full-frame one, and the crop model
    where the bundle has one), built from the bytes the bundle hashed (the file is not
    opened again: a swap after the check cannot run)."""

    def __init__(self, bundle: Bundle, precision: Precision = "int8", threads: int = 2) -> None:
        spec = bundle.spec.model
        self._full = _Model.open(
            bundle.model_bytes(precision), spec, threads, bundle.model_path(precision)
        )
        self._crop: _Model | None = None
        if spec.roi is not None:  # a bundle with a crop model loads it with the other
            self._crop = _Model.open(
                bundle.model_bytes(precision, roi=True),
                spec.roi,
                threads,
                bundle.root / spec.roi.model_file(precision),
            )
        self.roi: RoiSpec | None = spec.roi
        """the crop model's window rule (None: the bundle has none)"""
        self.precision = precision
        self.ready = False

    @property
    def crop_size(self) -> int | None:
        """The crop model's input side (None: the bundle has no crop model)."""
        return None if self._crop is None else self._crop.size[0]

    def warm_up(self, runs: int = 3) -> None:
        """Run the models a few times so the first real frame is not slow (then `ready`)."""
        for model in (self._full, self._crop):
            if model is None:
                continue
            w, h = model.size
            blank = np.zeros((h, w, 3), np.uint8)
            for _ in range(runs):
                model.run(blank, (w, h), None)
        self.ready = True
        log.info("segmenter (%s) warmed up", self.precision)

    def infer(self, image: npt.NDArray[np.uint8]) -> Segmentation:
        """Segment one whole BGR camera image with the full-frame model."""
        h, w = image.shape[:2]
        return self._full.run(image, (w, h), None)

    def infer_window(self, image: npt.NDArray[np.uint8], window: Window) -> Segmentation:
        """Segment one window of a BGR camera image with the crop model (`crop_size` not
        None), the window cut as the trainer cuts its crops (`Window.cut`)."""
        if self._crop is None:
            raise ValueError("the bundle has no crop model")
        h, w = image.shape[:2]
        return self._crop.run(window.cut(image, self._crop.size[0]), (w, h), window)
