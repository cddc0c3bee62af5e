"""A tiny colour-threshold segmenter in the SPEC bundle format, for tests and benchmarks.

Until the trainer's bundle exists, the daemon is exercised end to end with a real ONNX
model in onnxruntime that "segments" a red robot (with a yellow front marker) painted on
the floor by `edge_runtime.synthetic.scene`. Its heading output is the image direction
from the body's centroid to the marker's, which for an upright camera gives the right
quadrant of SPEC's heading (what the pose fit needs to break the footprint's symmetry).
Needs the `onnx` package (dev extra), imported lazily.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from nerfoot.formats.bundle import Bundle, RoiModel, write_bundle
from nerfoot.geometry import Camera, Footprint

BODY_RGB = (230, 30, 30)
"""Colour of the robot's body as painted by the synthetic scene."""
MARKER_RGB = (230, 230, 30)
"""Colour of the front marker (the part of the footprint ahead of x = front_x)."""
FLOOR_RGB = (128, 128, 128)
"""Colour of the drivable floor."""


@dataclass(frozen=True)
class ColourThreshold:
    """How sharply a pixel counts as robot: logit = gain * (r - b - offset), colours in
    [0, 1]. The synthetic scene's grey floor (r = b) is far from any threshold; the
    simulated room's wood (r - b up to about 0.35) needs `SIM_ROOM`, or its thousands of
    faintly weighted pixels pull the centroids the heading output is made of."""

    gain: float = 20.0
    offset: float = 0.4


SIM_ROOM = ColourThreshold(gain=60.0, offset=0.55)
"""For robots painted red and yellow in the simulated room (wood floors, pale walls)."""
_OPSET = 13


def build_model(
    width: int, height: int, quantize_input: bool, threshold: ColourThreshold | None = None
) -> bytes:
    """The serialised ONNX model: input `image` [1, 3, H, W] RGB in [0, 1]; outputs
    `footprint_logits` [1, 1, H/2, W/2] and `heading` [1, 2]. With `quantize_input` the
    input passes through uint8 QuantizeLinear/DequantizeLinear (the int8 file)."""
    import onnx  # noqa: PLC0415  (dev extra, only for synthetic bundles)
    from onnx import TensorProto, helper, numpy_helper  # noqa: PLC0415

    threshold = threshold or ColourThreshold()
    uu, vv = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    inits = [
        numpy_helper.from_array(uu[None, None], "grid_u"),
        numpy_helper.from_array(vv[None, None], "grid_v"),
        numpy_helper.from_array(np.array(threshold.gain, np.float32), "gain"),
        numpy_helper.from_array(np.array(threshold.offset, np.float32), "offset"),
        numpy_helper.from_array(np.array(1e-3, np.float32), "eps"),
        numpy_helper.from_array(np.array(-1.0, np.float32), "minus_one"),
        numpy_helper.from_array(np.array([1, 1], np.int64), "shape11"),
        numpy_helper.from_array(np.array([1, 2, 3], np.int64), "axes"),
        numpy_helper.from_array(np.array(1.0 / 255.0, np.float32), "q_scale"),
        numpy_helper.from_array(np.array(0, np.uint8), "q_zero"),
    ]
    nodes = []
    source = "image"
    if quantize_input:
        nodes += [
            helper.make_node("QuantizeLinear", ["image", "q_scale", "q_zero"], ["image_q"]),
            helper.make_node("DequantizeLinear", ["image_q", "q_scale", "q_zero"], ["image_dq"]),
        ]
        source = "image_dq"
    nodes += [
        helper.make_node("Split", [source], ["r", "g", "b"], axis=1),
        helper.make_node("Sub", ["r", "b"], ["rb"]),
        helper.make_node("Sub", ["rb", "offset"], ["rb0"]),
        helper.make_node("Mul", ["rb0", "gain"], ["body_logit"]),
        helper.make_node("Sub", ["g", "b"], ["gb"]),
        helper.make_node("Sub", ["gb", "offset"], ["gb0"]),
        helper.make_node("Mul", ["gb0", "gain"], ["yellow_logit"]),
        helper.make_node("Sigmoid", ["body_logit"], ["w_body"]),
        helper.make_node("Sigmoid", ["yellow_logit"], ["w_yellow"]),
        helper.make_node("Mul", ["w_body", "w_yellow"], ["w_mark"]),
        helper.make_node(
            "AveragePool", ["body_logit"], ["footprint_logits"], kernel_shape=[2, 2], strides=[2, 2]
        ),
    ]
    nodes += _heading_nodes()
    graph = helper.make_graph(
        nodes,
        "colour_threshold_segmenter",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, height, width])],
        [
            helper.make_tensor_value_info(
                "footprint_logits", TensorProto.FLOAT, [1, 1, height // 2, width // 2]
            ),
            helper.make_tensor_value_info("heading", TensorProto.FLOAT, [1, 2]),
        ],
        inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", _OPSET)], producer_name="nerfoot-synthetic"
    )
    model.ir_version = 8
    onnx.checker.check_model(model)
    data: bytes = model.SerializeToString()
    return data


def _heading_nodes() -> list[Any]:
    """The heading output's nodes: the centroids of the body's and the yellow mark's
    weights (`w_body`, `w_mark`), and the image direction from one to the other."""
    from onnx import helper  # noqa: PLC0415  (dev extra, only for synthetic bundles)

    nodes = []
    for w in ("w_body", "w_mark"):
        nodes += [
            helper.make_node("ReduceSum", [w, "axes"], [f"{w}_n0"], keepdims=1),
            helper.make_node("Add", [f"{w}_n0", "eps"], [f"{w}_n"]),
        ]
        for axis in ("u", "v"):
            nodes += [
                helper.make_node("Mul", [w, f"grid_{axis}"], [f"{w}_{axis}w"]),
                helper.make_node(
                    "ReduceSum", [f"{w}_{axis}w", "axes"], [f"{w}_{axis}s"], keepdims=1
                ),
                helper.make_node("Div", [f"{w}_{axis}s", f"{w}_n"], [f"{w}_{axis}"]),
            ]
    # heading ~ (cos, sin) = (-dv, -du): image up is the camera's forward, image left is CCW.
    for axis in ("u", "v"):
        nodes += [
            helper.make_node("Sub", [f"w_mark_{axis}", f"w_body_{axis}"], [f"d{axis}"]),
            helper.make_node("Mul", [f"d{axis}", "minus_one"], [f"nd{axis}"]),
            helper.make_node("Reshape", [f"nd{axis}", "shape11"], [f"h{axis}"]),
        ]
    nodes.append(helper.make_node("Concat", ["hv", "hu"], ["heading"], axis=1))
    return nodes


def make_synthetic_bundle(
    root: str | Path,
    cameras: Mapping[str, tuple[Camera, npt.ArrayLike]],
    footprint: Footprint,
    input_size: tuple[int, int] = (160, 120),
    metrics: Mapping[str, Any] | None = None,
    *,
    height_m: float = 0.3,
    robot_name: str = "synthetic",
    threshold: ColourThreshold | None = None,
    pose_error_px: float | None = None,
    crop_size: int | None = None,
) -> Bundle:
    """Write a verified `nerfoot-bundle/2` folder around the colour-threshold model, for a
    robot `height_m` tall (the box check projects that prism), thresholded by `threshold`;
    `pose_error_px`, where given, is every camera's (`cameras.<name>.pose_error_px`);
    `crop_size` adds the same model at that square input as the crop model (`model.roi`,
    the window rule `CROP_MARGIN` and `CROP_MIN_SIDE_PX`)."""
    root = Path(root)
    width, height = input_size
    scratch = root.parent / f".{root.name}.models"
    scratch.mkdir(parents=True, exist_ok=True)
    fp32, int8 = scratch / "model.onnx", scratch / "model.int8.onnx"
    fp32.write_bytes(build_model(width, height, False, threshold))
    int8.write_bytes(build_model(width, height, True, threshold))
    roi = None
    if crop_size is not None:
        roi = RoiModel(
            scratch / "model.roi.onnx",
            scratch / "model.roi.int8.onnx",
            {**_INPUT, "width": crop_size, "height": crop_size},
            threshold=0.5,
            margin=CROP_MARGIN,
            min_side_px=CROP_MIN_SIDE_PX,
        )
        roi.fp32.write_bytes(build_model(crop_size, crop_size, False, threshold))
        roi.int8.write_bytes(build_model(crop_size, crop_size, True, threshold))
    try:
        return write_bundle(
            root,
            robot_name=robot_name,
            footprint=footprint,
            height_m=height_m,
            cameras=cameras,
            fp32_model=fp32,
            int8_model=int8,
            input_spec={**_INPUT, "width": width, "height": height},
            outputs={"footprint_logits": "footprint_logits", "heading": "heading"},
            threshold=0.5,
            metrics=dict(metrics or {"note": "colour-threshold test model"}),
            pose_error_px=None if pose_error_px is None else dict.fromkeys(cameras, pose_error_px),
            roi=roi,
        )
    finally:
        for path in scratch.iterdir():
            path.unlink()
        scratch.rmdir()


_INPUT = {"order": "RGB", "layout": "NCHW", "mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0]}
CROP_MARGIN = 0.25
"""The test bundles' crop window margin: a quarter of the robot's box each side."""
CROP_MIN_SIDE_PX = 48.0
"""The test bundles' smallest crop window, camera pixels."""
