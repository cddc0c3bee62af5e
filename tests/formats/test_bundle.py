"""The bundle reader refuses what SPEC says a gateway must refuse, naming file and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from edge_runtime.synthetic.model import build_model, make_synthetic_bundle
from edge_runtime.synthetic.scene import default_camera
from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle, sha256_file
from nerfoot.geometry import Footprint

pytestmark = pytest.mark.gateway

FOOTPRINT = Footprint.rectangle(-0.3, 0.4, -0.25, 0.25)


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("b") / "bundle"
    make_synthetic_bundle(root, {"cam0": default_camera()}, FOOTPRINT)
    return root


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _edit(root: Path, change: dict[str, object]) -> None:
    meta = json.loads((root / "bundle.json").read_text())
    for dotted, value in change.items():
        *parents, last = dotted.split(".")
        node = meta
        for p in parents:
            node = node[p]
        node[last] = value
    (root / "bundle.json").write_text(json.dumps(meta))


def test_written_bundle_loads_with_geometry(bundle_dir: Path) -> None:
    bundle = load_bundle(bundle_dir)
    assert bundle.footprint.iou(FOOTPRINT) == pytest.approx(1.0)
    cam = bundle.camera("cam0")
    camera, T = default_camera()
    np.testing.assert_allclose(cam.T_cam_floor, T)
    assert cam.camera.width == camera.width
    assert bundle.model_path("int8").name == "model.int8.onnx"
    assert (bundle_dir / "report").is_dir()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"format": "nerfoot-bundle/0"}, "format"),
        ({"robot.footprint_m": [[0, 0], [1, 1]]}, "robot.footprint_m"),
        ({"cameras.cam0.K": [[1, 0], [0, 1]]}, "cameras.cam0.K"),
        ({"model.outputs.heading": "yaw"}, "model.outputs.heading"),
        ({"model.input.width": 99}, "model.input"),
        ({"files.model.onnx": "0" * 64}, "files.model.onnx"),
    ],
)
def test_bad_bundle_names_field(
    bundle_dir: Path, tmp_path: Path, change: dict[str, object], field: str
) -> None:
    root = _copy(bundle_dir, tmp_path / "b")
    if "files.model.onnx" in change:
        meta = json.loads((root / "bundle.json").read_text())
        meta["files"]["model.onnx"] = "0" * 64
        (root / "bundle.json").write_text(json.dumps(meta))
    else:
        _edit(root, change)
    with pytest.raises(InputError) as err:
        load_bundle(root)
    assert f"bundle.json: {field}" in str(err.value)


def test_tampered_model_and_wrong_shape(bundle_dir: Path, tmp_path: Path) -> None:
    root = _copy(bundle_dir, tmp_path / "b")
    (root / "model.int8.onnx").write_bytes(b"not onnx")
    with pytest.raises(InputError, match="sha256 mismatch"):
        load_bundle(root)
    # right hash, wrong model: an input of another size is caught by onnxruntime's shapes
    (root / "model.int8.onnx").write_bytes(build_model(64, 48, quantize_input=True))
    meta = json.loads((root / "bundle.json").read_text())
    meta["files"]["model.int8.onnx"] = sha256_file(root / "model.int8.onnx")
    (root / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"model\.input"):
        load_bundle(root)
    load_bundle(root, precisions=("fp32",))


def test_missing_bundle(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a bundle"):
        load_bundle(tmp_path)
