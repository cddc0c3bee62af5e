"""Run a bundle's segmenter in onnxruntime the way a gateway does: no torch.

The session is the gateway's own (`edge_runtime.perception.segmenter.open_session`).

Pre-processing follows SPEC (resize to the input size, RGB, [0, 1], (x - mean) / std);
post-processing resizes the logits bilinearly to the camera image and thresholds
`sigmoid(logit) > threshold`, i.e. `logit > log(t / (1 - t))`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from edge_runtime.perception.segmenter import logit, model_input, open_session

DEFAULT_THREADS = 2


@dataclass(frozen=True)
class InputContract:
    """bundle.json `model.input` as used here."""

    width: int
    height: int
    mean: Sequence[float]
    std: Sequence[float]
    order: str = "RGB"


class OnnxSegmenter:
    """One ONNX segmenter model: image in, footprint mask (camera size) and heading out."""

    def __init__(
        self,
        path: Path,
        contract: InputContract,
        outputs: tuple[str, str],
        threshold: float = 0.5,
        threads: int = DEFAULT_THREADS,
    ) -> None:
        self.session = open_session(path, threads)
        self.contract = contract
        self.outputs = list(outputs)
        self.input_name = self.session.get_inputs()[0].name
        self.logit_threshold = logit(threshold)

    def run(
        self, x: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Raw outputs (logits [1, 1, h, w], heading [1, 2]) for a pre-processed input."""
        logits, heading = self.session.run(self.outputs, {self.input_name: x})
        return logits, heading

    def logits(
        self, image_rgb: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.float32], float, float]:
        """(footprint logits resized bilinearly to the image, heading radians, network ms)."""
        c = self.contract
        x = model_input(image_rgb, (c.width, c.height), c.mean, c.std, c.order == "BGR")
        t0 = time.perf_counter()
        logits, heading = self.run(x)
        ms = 1000.0 * (time.perf_counter() - t0)
        h, w = image_rgb.shape[:2]
        up = np.asarray(cv2.resize(logits[0, 0], (w, h), interpolation=cv2.INTER_LINEAR))
        return up, float(np.arctan2(heading[0, 1], heading[0, 0])), ms

    def predict(
        self, image_rgb: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.bool_], float, float]:
        """(footprint mask at the image's size, heading radians, network milliseconds)."""
        up, heading, ms = self.logits(image_rgb)
        return up > self.logit_threshold, heading, ms
