"""The bundle reader refuses what SPEC says a gateway must refuse, naming file and field."""

from __future__ import annotations

import json
import os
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


def _edit(root: Path, change: dict[tuple[str, ...], object]) -> None:
    """Set bundle.json's value at each key path (a path's parts may hold dots: file names)."""
    meta = json.loads((root / "bundle.json").read_text())
    for (*parents, last), value in change.items():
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
    ("bundle", "change", "field"),
    [
        ("plain", {("format",): "nerfoot-bundle/0"}, "format"),
        ("plain", {("robot", "footprint_m"): [[0, 0], [1, 1]]}, "robot.footprint_m"),
        ("plain", {("cameras", "cam0", "K"): [[1, 0], [0, 1]]}, "cameras.cam0.K"),
        ("plain", {("model", "outputs", "heading"): "yaw"}, "model.outputs.heading"),
        ("plain", {("model", "input", "width"): 99}, "model.input"),
        ("plain", {("files", "model.onnx"): "0" * 64}, "files.model.onnx"),
        ("crops", {("format",): "nerfoot-bundle/1"}, "model.roi"),
        ("crops", {("model", "roi", "input", "width"): 80}, "model.roi.input"),
        ("crops", {("model", "roi", "margin"): -0.1}, "model.roi.margin"),
        ("crops", {("files", "model.roi.int8.onnx"): "0" * 64}, "files.model.roi.int8.onnx"),
    ],
)
def test_bad_bundle_names_field(
    bundle: str,
    change: dict[tuple[str, ...], object],
    field: str,
    tmp_path: Path,
    request: pytest.FixtureRequest,
) -> None:
    source = request.getfixturevalue("bundle_dir" if bundle == "plain" else "crop_bundle_dir")
    root = _copy(source, tmp_path / "b")
    _edit(root, change)
    with pytest.raises(InputError) as err:
        load_bundle(root)
    assert f"bundle.json: {field}" in str(err.value) and err.value.field == field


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


@pytest.mark.parametrize(
    ("field", "name"),
    [
        ("model.int8", "../model.int8.onnx"),
        ("model.fp32", "ABSOLUTE"),
        ("model.int8", "sub/model.int8.onnx"),
        ("files", "../outside.onnx"),
        ("files", ".."),
    ],
)
def test_file_names_must_be_plain(bundle_dir: Path, tmp_path: Path, field: str, name: str) -> None:
    # a real file outside the bundle, with its true hash: only the name is wrong
    root = _copy(bundle_dir, tmp_path / "b")
    outside = tmp_path / "outside.onnx"
    outside.write_bytes((root / "model.int8.onnx").read_bytes())
    name = str(outside) if name == "ABSOLUTE" else name
    meta = json.loads((root / "bundle.json").read_text())
    if field == "files":
        meta["files"][name] = sha256_file(outside)
    else:
        meta["model"][field.split(".")[1]] = name
        meta["files"][name] = sha256_file(outside)
    (root / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(InputError) as err:
        load_bundle(root)
    assert f"bundle.json: {field}: " in str(err.value)
    assert "is not a plain file name inside the bundle" in str(err.value)


def test_symlinked_model_is_refused(bundle_dir: Path, tmp_path: Path) -> None:
    root = _copy(bundle_dir, tmp_path / "b")
    outside = tmp_path / "outside.onnx"
    (root / "model.int8.onnx").rename(outside)
    (root / "model.int8.onnx").symlink_to(outside)  # same bytes, same hash, outside the bundle
    with pytest.raises(InputError, match=r"model\.int8\.onnx: is a symbolic link"):
        load_bundle(root)


def test_name_too_long_is_an_input_error(bundle_dir: Path, tmp_path: Path) -> None:
    # ENAMETOOLONG: a plain name the kernel refuses, an OSError even for root
    root = _copy(bundle_dir, tmp_path / "b")
    meta = json.loads((root / "bundle.json").read_text())
    meta["files"]["m" * 300] = "0" * 64
    (root / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="cannot read: File name too long"):
        load_bundle(root)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a mode-000 file")
def test_unreadable_model_is_an_input_error(bundle_dir: Path, tmp_path: Path) -> None:
    root = _copy(bundle_dir, tmp_path / "b")
    (root / "model.int8.onnx").chmod(0)
    with pytest.raises(InputError, match="cannot read: Permission denied"):
        load_bundle(root)


def test_model_runs_from_the_bytes_hashed(bundle_dir: Path, tmp_path: Path) -> None:
    from edge_runtime.perception.segmenter import Segmenter

    root = _copy(bundle_dir, tmp_path / "b")
    bundle = load_bundle(root, precisions=("int8",))
    camera, _ = default_camera()
    image = np.zeros((camera.height, camera.width, 3), np.uint8)
    # swapped after the check for a valid model of another input size, then removed: the
    # segmenter runs the verified model all the same
    (root / "model.int8.onnx").write_bytes(build_model(64, 48, quantize_input=True))
    assert Segmenter(bundle, "int8", threads=1).infer(image).image_size == image.shape[1::-1]
    (root / "model.int8.onnx").unlink()
    assert Segmenter(bundle, "int8", threads=1).infer(image).image_size == image.shape[1::-1]


@pytest.fixture(scope="module")
def crop_bundle_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("b2") / "bundle"
    make_synthetic_bundle(root, {"cam0": default_camera()}, FOOTPRINT, crop_size=64)
    return root


def test_a_crop_model_is_verified_and_kept_as_hashed(crop_bundle_dir: Path) -> None:
    bundle = load_bundle(crop_bundle_dir)
    roi = bundle.spec.model.roi
    assert bundle.spec.format == "nerfoot-bundle/2" and roi is not None
    assert (roi.input.width, roi.input.height) == (64, 64)
    assert bundle.model_bytes("int8", roi=True) == (crop_bundle_dir / roi.int8).read_bytes()
    assert set(bundle.spec.files) >= {"model.roi.onnx", "model.roi.int8.onnx"}


def test_format_1_still_reads(tmp_path: Path, bundle_dir: Path) -> None:
    root = _copy(bundle_dir, tmp_path / "old")
    _edit(root, {("format",): "nerfoot-bundle/1"})
    assert load_bundle(root).spec.model.roi is None
