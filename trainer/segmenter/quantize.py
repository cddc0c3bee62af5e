"""Static int8 quantisation (onnxruntime, QDQ) calibrated on dataset images.

`quant_pre_process` runs onnxruntime's graph optimisation and shape inference first; then
`quantize_static` inserts QuantizeLinear/DequantizeLinear pairs with activation ranges
from the calibration images. Which settings are fastest was measured on this CPU (see
docs/segmenter.md): the defaults here are the measured winners. The one that matters
most: Relu is quantised with its convolution, so consecutive QLinearConv nodes chain in
uint8; without it each convolution leaves a DequantizeLinear -> QuantizeLinear pair behind
and int8 ran slower than fp32 (3.52 vs 3.44 ms).
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import onnx
from onnxruntime.quantization import (
    CalibrationDataReader,
    CalibrationMethod,
    QuantFormat,
    QuantType,
    quantize_static,
)
from onnxruntime.quantization.shape_inference import quant_pre_process
from pydantic import Field

from trainer.pipeline.settings import Settings
from trainer.segmenter.export import INPUT_NAME

log = logging.getLogger(__name__)


class QuantSettings(Settings):
    """Static quantisation choices (measured: see docs/segmenter.md)."""

    per_channel: bool = Field(default=True, description="weights quantised per output channel")
    fmt: Literal["qdq", "qoperator"] = Field(
        default="qdq",
        description=(
            '"qdq" (QuantizeLinear/DequantizeLinear pairs) or "qoperator" (QLinearConv...)'
        ),
    )
    op_types: tuple[str, ...] = Field(
        default=("Conv", "Relu", "Add", "Resize", "ConvTranspose"),
        description="operator types to quantise; others stay fp32",
    )
    exclude_first: bool = Field(
        default=True,
        description="keep the first convolution (3-channel RGB input) in fp32: measured faster",
    )
    exclude_mask_head: bool = Field(
        default=False,
        description=(
            "keep the last convolution (the footprint logits) in fp32; the heading head (pooling, "
            "Gemm) is never quantised: it is tiny and its ops are not in `op_types`"
        ),
    )
    method: Literal["minmax", "percentile", "entropy"] = Field(
        default="minmax", description="calibration method"
    )
    extra: dict[str, Any] = Field(
        default_factory=dict, description="extra_options of onnxruntime's quantize_static"
    )


class _Reader(CalibrationDataReader):  # type: ignore[misc]
    """Feeds pre-processed calibration images to the calibrator, one per call."""

    def __init__(self, batch: npt.NDArray[np.float32]) -> None:
        self._it: Iterator[npt.NDArray[np.float32]] = iter(batch)

    def get_next(self) -> dict[str, npt.NDArray[np.float32]] | None:
        x = next(self._it, None)
        return None if x is None else {INPUT_NAME: x[None]}


def _conv_names(model: onnx.ModelProto) -> list[str]:
    return [n.name for n in model.graph.node if n.op_type in ("Conv", "ConvTranspose")]


def quantize(
    fp32_path: Path, int8_path: Path, calibration: npt.NDArray[np.float32], settings: QuantSettings
) -> None:
    """Write the static int8 model of `fp32_path`, calibrated on `calibration` [N, 3, H, W]."""
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
        model = onnx.load(str(pre))
        convs = _conv_names(model)
        exclude = [convs[0]] if settings.exclude_first and convs else []
        if settings.exclude_mask_head and convs:
            exclude.append(convs[-1])
        method = {
            "minmax": CalibrationMethod.MinMax,
            "percentile": CalibrationMethod.Percentile,
            "entropy": CalibrationMethod.Entropy,
        }[settings.method]
        quantize_static(
            str(pre),
            str(int8_path),
            _Reader(calibration),
            quant_format=QuantFormat.QDQ if settings.fmt == "qdq" else QuantFormat.QOperator,
            op_types_to_quantize=list(settings.op_types),
            per_channel=settings.per_channel,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            nodes_to_exclude=exclude,
            calibrate_method=method,
            extra_options=dict(settings.extra),
        )
    log.info("quantised %s -> %s (excluded: %s)", fp32_path.name, int8_path.name, exclude)
