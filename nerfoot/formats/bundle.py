"""The model bundle `nerfoot-bundle/2` (and `/1`, still read): the one reader/verifier and
the one writer. `/2` adds the optional crop model, `model.roi` (docs/bundle.md).

The trainer's bundle stage writes a bundle with `write_bundle`; the gateway opens it with
`load_bundle`, which refuses (with `InputError` naming the file and the field) a bundle
whose format, hashes, footprint, cameras or ONNX input/output names and shapes do not
match SPEC, so a daemon never drives a robot from a bundle it cannot trust.

File names in bundle.json are plain names inside the bundle (no separators, no `..`, no
symbolic links), each file is read once, and the models are kept as the bytes that were
hashed: a file swapped after the check is never the one run. Any I/O error is InputError.
"""

from __future__ import annotations

import dataclasses
import datetime
import errno
import hashlib
import json
import logging
import os
import shutil
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator

from nerfoot.atomic import atomic_path, write_text
from nerfoot.errors import InputError
from nerfoot.formats.signature import verify_signature
from nerfoot.geometry import Camera, Footprint, floor_homography
from nerfoot.geometry.types import Mat3, Mat4

log = logging.getLogger(__name__)

FORMAT = "nerfoot-bundle/2"
FORMATS = ("nerfoot-bundle/1", FORMAT)
"""Formats read: `/1` is `/2` without `model.roi`."""
BUNDLE_JSON = "bundle.json"
Precision = Literal["fp32", "int8"]
PRECISIONS: tuple[Precision, ...] = ("fp32", "int8")
_HASH_CHUNK = 1 << 20


def _plain_name(name: str) -> str:
    """`name` if it names a file directly inside the bundle folder: no separator, no `.` or
    `..`, nothing absolute (a bundle must not make the gateway hash and run outside files)."""
    if name in ("", ".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"{name!r} is not a plain file name inside the bundle")
    return name


PlainName = Annotated[str, AfterValidator(_plain_name)]


def _matrix(value: Any, rows: int, cols: int, name: str) -> list[list[float]]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (rows, cols) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite {rows}x{cols} matrix")
    return arr.tolist()  # type: ignore[no-any-return]


class _Strict(BaseModel):
    # Known sections are strict about their types; unknown extra keys are kept (SPEC says
    # bundle.json holds "at least" these fields, so a newer trainer may add more).
    model_config = ConfigDict(extra="allow", frozen=True)


class RobotSpec(_Strict):
    """bundle.json `robot`: which robot the model segments and its footprint."""

    name: str = Field(min_length=1, description="robot name, e.g. husky")
    footprint_m: list[tuple[float, float]] = Field(
        min_length=3, description="footprint polygon in the robot frame, metres, CCW"
    )
    height_m: float = Field(gt=0, description="robot height, metres")


class CameraSpec(_Strict):
    """bundle.json `cameras.<name>`: one calibration camera's intrinsics and floor pose."""

    width: int = Field(gt=0, description="image width, pixels")
    height: int = Field(gt=0, description="image height, pixels")
    K: list[list[float]] = Field(description="3x3 intrinsic matrix")
    dist: list[float] = Field(default_factory=lambda: [0.0] * 5, description="k1, k2, p1, p2, k3")
    T_cam_floor: list[list[float]] = Field(description="4x4 camera pose over the floor frame")
    H_img_floor: list[list[float]] = Field(description="3x3 floor (x, y, 1) to image pixels")
    pose_error_px: float | None = Field(
        default=None,
        ge=0,
        description="the gateway's single-frame pose error on this camera's capture, image "
        "pixels (95th percentile; trainer.calibrate.perception); None: not measured",
    )

    @field_validator("K", "H_img_floor")
    @classmethod
    def _is_3x3(cls, v: Any) -> list[list[float]]:
        return _matrix(v, 3, 3, "value")

    @field_validator("T_cam_floor")
    @classmethod
    def _is_4x4(cls, v: Any) -> list[list[float]]:
        return _matrix(v, 4, 4, "value")

    @field_validator("dist")
    @classmethod
    def _is_dist(cls, v: list[float]) -> list[float]:
        if len(v) > 5 or not all(np.isfinite(v)):
            raise ValueError("dist holds at most 5 finite coefficients (k1, k2, p1, p2, k3)")
        return v


class InputSpec(_Strict):
    """bundle.json `model.input`: how a camera image becomes the network's input tensor."""

    width: int = Field(gt=0, description="input width, pixels")
    height: int = Field(gt=0, description="input height, pixels")
    order: Literal["RGB", "BGR"] = Field(default="RGB", description="channel order")
    layout: Literal["NCHW"] = Field(default="NCHW", description="tensor layout")
    mean: tuple[float, float, float] = Field(default=(0.0, 0.0, 0.0), description="per channel")
    std: tuple[float, float, float] = Field(default=(1.0, 1.0, 1.0), description="per channel")
    letterbox: bool = Field(default=False, description="letterboxed resize instead of stretch")

    @field_validator("std")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(v) <= 0:
            raise ValueError("std must be positive")
        return v


class OutputSpec(_Strict):
    """bundle.json `model.outputs`: ONNX output names."""

    footprint_logits: str = Field(min_length=1, description="[1, 1, h, w] per-pixel logits")
    heading: str = Field(min_length=1, description="[1, 2] (cos, sin) of the heading")


class RoiSpec(_Strict):
    """bundle.json `model.roi`: the crop model, run on a square window around each tracked
    robot (`nerfoot.geometry.window.robot_window`) resized to its input."""

    fp32: PlainName = Field(default="model.roi.onnx", description="fp32 ONNX file")
    int8: PlainName = Field(
        default="model.roi.int8.onnx", description="statically quantised ONNX file"
    )
    input: InputSpec
    outputs: OutputSpec
    threshold: float = Field(default=0.5, gt=0, lt=1, description="sigmoid(logit) threshold")
    margin: float = Field(
        ge=0,
        le=2,
        description="the window's margin around the robot's image box, a fraction of the "
        "box's longer side on each side",
    )
    min_side_px: float = Field(
        gt=0, description="the smallest window side, camera pixels (bounds the zoom)"
    )

    @field_validator("input")
    @classmethod
    def _square(cls, v: InputSpec) -> InputSpec:
        if v.width != v.height or v.letterbox:
            raise ValueError("the crop model's input is square and not letterboxed")
        return v

    def model_file(self, precision: Precision) -> str:
        """The file name of the crop model of `precision`."""
        return self.int8 if precision == "int8" else self.fp32


class ModelSpec(_Strict):
    """bundle.json `model`: the two ONNX files and their contract."""

    fp32: PlainName = Field(default="model.onnx", description="fp32 ONNX file")
    int8: PlainName = Field(default="model.int8.onnx", description="statically quantised ONNX file")
    input: InputSpec
    outputs: OutputSpec
    threshold: float = Field(default=0.5, gt=0, lt=1, description="sigmoid(logit) threshold")
    roi: RoiSpec | None = Field(
        default=None, description="the crop model (format /2; absent: full frames only)"
    )


class BundleSpec(_Strict):
    """The whole of bundle.json."""

    format: str = Field(description=f"one of {', '.join(FORMATS)}")
    robot: RobotSpec
    cameras: dict[str, CameraSpec] = Field(min_length=1)
    model: ModelSpec
    metrics: dict[str, Any] = Field(default_factory=dict)
    files: dict[str, str] = Field(description="file name -> sha256 hex digest")

    @field_validator("files")
    @classmethod
    def _plain_names(cls, v: dict[str, str]) -> dict[str, str]:
        for name in v:
            _plain_name(name)
        return v

    def model_file(self, precision: Precision) -> str:
        """The file name of the model of `precision`."""
        return self.model.int8 if precision == "int8" else self.model.fp32


@dataclass(frozen=True)
class BundleCamera:
    """One calibration camera of a bundle, as geometry-core objects."""

    name: str
    camera: Camera
    T_cam_floor: Mat4
    H_img_floor: Mat3
    pose_error_px: float | None = None
    """the gateway's pose error measured on this camera's capture (image pixels), if any"""


IDENTITY_KEYS = ("robot", "sha256", "created", "signed_by")
"""The keys of `Bundle.identity`, in its order (a gateway without a bundle reports each as
None)."""


@dataclass(frozen=True)
class Bundle:
    """A verified bundle: its folder, its parsed bundle.json and geometry-core objects."""

    root: Path
    spec: BundleSpec
    footprint: Footprint
    cameras: Mapping[str, BundleCamera]
    models: Mapping[Precision, bytes]
    """the ONNX bytes of each precision loaded, exactly as hashed"""
    roi_models: Mapping[Precision, bytes] = dataclasses.field(default_factory=dict)
    """the crop model's ONNX bytes of each precision loaded (empty: no `model.roi`)"""
    sha256: str = ""
    """sha256 of bundle.json as loaded: the bundle's identity (it holds every file's hash)"""
    signed_by: str | None = None
    """the public key (hex) whose signature was verified, when one was required"""
    created: str = ""
    """when bundle.json was written (its modification time, ISO 8601 UTC to the second):
    kept out of the file, so that the same inputs give the same bundle and hash"""

    def identity(self) -> dict[str, str | None]:
        """Who the bundle is, as the gateway reports it: its robot's name, the sha256 of its
        bundle.json, when that was written, and the verified signer (None: not required)."""
        values = (self.spec.robot.name, self.sha256, self.created, self.signed_by)
        return dict(zip(IDENTITY_KEYS, values, strict=True))

    def model_path(self, precision: Precision = "int8") -> Path:
        """The ONNX file of `precision` ("fp32" or "int8"), for tools that take a path; the
        gateway runs `model_bytes`, which cannot have changed since they were hashed."""
        return self.root / self.spec.model_file(precision)

    def model_bytes(self, precision: Precision = "int8", *, roi: bool = False) -> bytes:
        """The verified ONNX bytes of `precision`, of the crop model with `roi` (InputError
        if it was not loaded)."""
        models = self.roi_models if roi else self.models
        if precision not in models:
            what = "crop model" if roi else "model"
            raise InputError(f"the {precision} {what} was not loaded", path=self.root)
        return models[precision]

    def camera(self, name: str) -> BundleCamera:
        """The calibration camera `name`, or an InputError listing the known ones."""
        if name not in self.cameras:
            known = ", ".join(sorted(self.cameras))
            raise InputError(f"no camera {name!r} (bundle has: {known})", path=self.root)
        return self.cameras[name]


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file, read in chunks."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(_HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _field_name(loc: Sequence[int | str]) -> str:
    return ".".join(str(p) for p in loc)


def _parse(path: Path) -> tuple[BundleSpec, bytes]:
    """The spec in bundle.json and the bytes it was parsed from (what a signature covers)."""
    try:
        data = path.read_bytes()
        raw = json.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise InputError("not a bundle: file missing", path=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable JSON ({exc})", path=path) from None
    if not isinstance(raw, dict):
        raise InputError("must hold a JSON object", path=path)
    if raw.get("format") not in FORMATS:
        raise InputError(
            f"is {raw.get('format')!r}, expected one of {', '.join(map(repr, FORMATS))}",
            path=path,
            field="format",
        )
    try:
        spec = BundleSpec.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(err["msg"], path=path, field=_field_name(err["loc"])) from None
    if spec.model.roi is not None and spec.format != FORMAT:
        raise InputError(f"a crop model needs {FORMAT!r}", path=path, field="model.roi")
    return spec, data


def _read_plain(path: Path) -> bytes:
    """The bytes of the regular file `path`, never through a symbolic link, read once;
    any I/O error (missing, permission, EIO, a name too long) as InputError."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise InputError("file listed in bundle.json is missing", path=path) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError("is a symbolic link, not a file in the bundle", path=path) from None
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    try:
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise InputError("not a regular file", path=path)
            return f.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None


def _model_files(spec: BundleSpec, precisions: Sequence[Precision]) -> list[str]:
    """The files of the models of `precisions`, the crop model's included."""
    roi = spec.model.roi
    names = [spec.model_file(p) for p in precisions]
    return names + ([roi.model_file(p) for p in precisions] if roi is not None else [])


def _verify_files(
    root: Path, spec: BundleSpec, precisions: Sequence[Precision]
) -> dict[str, bytes]:
    """Check every listed file's sha256; the bytes of the models of `precisions` (the crop
    model's too), as hashed, by file name."""
    meta = root / BUNDLE_JSON
    for name in _model_files(spec, precisions):
        if name not in spec.files:
            raise InputError("no sha256 for this model file", path=meta, field=f"files.{name}")
    verified = {}
    for name, expected in spec.files.items():
        data = _read_plain(root / name)
        actual = hashlib.sha256(data).hexdigest()
        if actual != expected.lower():
            raise InputError(
                f"sha256 mismatch: file has {actual[:12]}..., bundle.json says {expected[:12]}...",
                path=meta,
                field=f"files.{name}",
            )
        verified[name] = data
    return {name: verified[name] for name in _model_files(spec, precisions)}


def _geometry(root: Path, spec: BundleSpec) -> tuple[Footprint, dict[str, BundleCamera]]:
    meta = root / BUNDLE_JSON
    try:
        footprint = Footprint.from_json(spec.robot.footprint_m)
    except ValueError as exc:
        raise InputError(str(exc), path=meta, field="robot.footprint_m") from None
    cameras = {}
    for name, cam in spec.cameras.items():
        T = np.asarray(cam.T_cam_floor, dtype=np.float64)
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise InputError(
                "not a rigid transform", path=meta, field=f"cameras.{name}.T_cam_floor"
            )
        camera = Camera.from_K(cam.K, cam.width, cam.height, cam.dist)
        cameras[name] = BundleCamera(
            name, camera, T, np.asarray(cam.H_img_floor, np.float64), cam.pose_error_px
        )
    return footprint, cameras


def _dims(shape: Sequence[Any]) -> list[int | None]:
    return [d if isinstance(d, int) and d > 0 else None for d in shape]


def _verify_model(
    model: bytes, path: Path, spec: ModelSpec | RoiSpec, meta: Path, key: str = "model"
) -> None:
    """Open `model` (the bytes of `path`) in onnxruntime and check its input and outputs
    against bundle.json's `key` (`model` or `model.roi`)."""
    import onnxruntime as ort  # noqa: PLC0415  (heavy: only when a bundle is verified)

    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    options.log_severity_level = 3  # no warnings about unused initialisers
    options.intra_op_num_threads = 1
    try:
        session = ort.InferenceSession(
            model, sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # onnxruntime raises its own untyped errors for bad files
        raise InputError(f"onnxruntime cannot load the model ({exc})", path=path) from None
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise InputError(f"model has {len(inputs)} inputs, expected 1", path=path)
    want_in = [1, 3, spec.input.height, spec.input.width]
    got_in = _dims(inputs[0].shape)
    if len(got_in) != 4 or any(
        g is not None and g != w for g, w in zip(got_in, want_in, strict=True)
    ):
        raise InputError(
            f"input {inputs[0].name!r} has shape {inputs[0].shape}, bundle.json says {want_in}",
            path=meta,
            field=f"{key}.input",
        )
    outputs = {o.name: _dims(o.shape) for o in session.get_outputs()}
    names = spec.outputs
    for field, name, rank, fixed in (
        ("footprint_logits", names.footprint_logits, 4, {0: 1, 1: 1}),
        ("heading", names.heading, 2, {0: 1, 1: 2}),
    ):
        if name not in outputs:
            raise InputError(
                f"model {path.name} has no output {name!r} (has: {', '.join(outputs)})",
                path=meta,
                field=f"{key}.outputs.{field}",
            )
        shape = outputs[name]
        if len(shape) != rank or any(shape[i] not in (None, v) for i, v in fixed.items()):
            raise InputError(
                f"output {name!r} of {path.name} has shape {shape}, wrong for {field}",
                path=meta,
                field=f"{key}.outputs.{field}",
            )


def load_bundle(
    root: str | Path,
    precisions: Sequence[Precision] = PRECISIONS,
    verify_models: bool = True,
    public_key: Path | None = None,
) -> Bundle:
    """Open and verify a bundle folder: format, schema, sha256 of every file, footprint,
    cameras, and (with `verify_models`) each model of `precisions` opened in onnxruntime
    with its input and output names and shapes checked; the bundle keeps those models'
    bytes. With `public_key`, bundle.sig must be that key's signature of bundle.json
    (`nerfoot.formats.signature`). Raises InputError naming the file and field of the
    first problem."""
    root = Path(root)
    meta = root / BUNDLE_JSON
    spec, data = _parse(meta)
    signed_by = None if public_key is None else verify_signature(root, data, public_key)
    files = _verify_files(root, spec, precisions)
    footprint, cameras = _geometry(root, spec)
    models = {p: files[spec.model_file(p)] for p in precisions}
    roi = spec.model.roi
    roi_models = {p: files[roi.model_file(p)] for p in precisions} if roi is not None else {}
    if verify_models:
        for precision, model in models.items():
            _verify_model(model, root / spec.model_file(precision), spec.model, meta)
        if roi is not None:
            for precision, model in roi_models.items():
                _verify_model(model, root / roi.model_file(precision), roi, meta, "model.roi")
    log.info("bundle %s verified (robot %s, %d cameras)", root, spec.robot.name, len(cameras))
    return Bundle(
        root=root,
        spec=spec,
        footprint=footprint,
        cameras=cameras,
        models=models,
        roi_models=roi_models,
        sha256=hashlib.sha256(data).hexdigest(),
        signed_by=signed_by,
        created=_written_at(meta),
    )


def _written_at(path: Path) -> str:
    """A file's modification time, ISO 8601 UTC to the second ("" if it cannot be read)."""
    try:
        mtime = path.stat().st_mtime
    except OSError:
        return ""
    return datetime.datetime.fromtimestamp(mtime, datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def camera_entry(
    camera: Camera, T_cam_floor: npt.ArrayLike, pose_error_px: float | None = None
) -> dict[str, Any]:
    """A bundle.json `cameras.<name>` object for a camera at `T_cam_floor` (H computed),
    with the pose error measured on its capture where there is one."""
    T = np.asarray(T_cam_floor, dtype=np.float64)
    entry: dict[str, Any] = {
        "width": camera.width,
        "height": camera.height,
        "K": camera.K.tolist(),
        "dist": list(camera.dist),
        "T_cam_floor": T.tolist(),
        "H_img_floor": floor_homography(camera.K, T).tolist(),
    }
    if pose_error_px is not None:
        entry["pose_error_px"] = pose_error_px
    return entry


@dataclass(frozen=True)
class RoiModel:
    """The crop model a bundle is written with: its two ONNX files and contract."""

    fp32: Path
    int8: Path
    input_spec: Mapping[str, Any]
    """bundle.json `model.roi.input`"""
    threshold: float
    margin: float
    min_side_px: float

    def entry(self, outputs: Mapping[str, str]) -> dict[str, Any]:
        """The `model.roi` object (the crop model has the full-frame model's outputs)."""
        return {
            "fp32": "model.roi.onnx",
            "int8": "model.roi.int8.onnx",
            "input": dict(self.input_spec),
            "outputs": dict(outputs),
            "threshold": self.threshold,
            "margin": self.margin,
            "min_side_px": self.min_side_px,
        }


def write_bundle(
    root: str | Path,
    *,
    robot_name: str,
    footprint: Footprint,
    height_m: float,
    cameras: Mapping[str, tuple[Camera, npt.ArrayLike]],
    fp32_model: str | Path,
    int8_model: str | Path,
    input_spec: Mapping[str, Any],
    outputs: Mapping[str, str],
    threshold: float = 0.5,
    metrics: Mapping[str, Any] | None = None,
    report_dir: str | Path | None = None,
    pose_error_px: Mapping[str, float] | None = None,
    roi: RoiModel | None = None,
) -> Bundle:
    """Write a complete bundle folder atomically and return it verified by `load_bundle`.

    `cameras` maps a capture name to (Camera, T_cam_floor); `input_spec` and `outputs` are
    the bundle.json `model.input` and `model.outputs` objects; the two ONNX files are
    copied in and hashed; `report_dir`, when given, is copied to `report/`; `pose_error_px`
    gives cameras their measured pose error (`cameras.<name>.pose_error_px`); `roi` adds
    the crop model (`model.roi`). A bundle that would not verify is never left behind
    (InputError, old folder untouched).
    """
    root = Path(root)
    with atomic_path(root) as tmp:
        tmp.mkdir(parents=True)
        copies = {"model.onnx": fp32_model, "model.int8.onnx": int8_model}
        if roi is not None:
            copies.update({"model.roi.onnx": roi.fp32, "model.roi.int8.onnx": roi.int8})
        for name, source in copies.items():
            shutil.copyfile(source, tmp / name)
        (tmp / "report").mkdir()
        if report_dir is not None:
            shutil.copytree(report_dir, tmp / "report", dirs_exist_ok=True)
        files = {name: sha256_file(tmp / name) for name in copies}
        spec = {
            "format": FORMAT,
            "robot": {"name": robot_name, "footprint_m": footprint.to_json(), "height_m": height_m},
            "cameras": {
                name: camera_entry(cam, T, (pose_error_px or {}).get(name))
                for name, (cam, T) in cameras.items()
            },
            "model": {
                "fp32": "model.onnx",
                "int8": "model.int8.onnx",
                "input": dict(input_spec),
                "outputs": dict(outputs),
                "threshold": threshold,
                **({"roi": roi.entry(outputs)} if roi is not None else {}),
            },
            "metrics": dict(metrics or {}),
            "files": files,
        }
        (tmp / BUNDLE_JSON).write_text(json.dumps(spec, indent=2) + "\n", encoding="utf-8")
        load_bundle(tmp)
    return load_bundle(root, verify_models=False)


def add_camera(
    root: str | Path,
    name: str,
    camera: Camera,
    T_cam_floor: npt.ArrayLike,
    *,
    replace: bool = False,
    metrics: Mapping[str, Any] | None = None,
    pose_error_px: float | None = None,
) -> Bundle:
    """Add (or with `replace`, overwrite) `cameras.<name>` of a verified bundle, with its
    measured `pose_error_px` and `metrics` kept as `metrics.calibration.<name>`; every
    listed file re-hashed, the new bundle.json checked like `load_bundle` before it is
    renamed over the old one, so a reader sees the old bundle or the new one. InputError,
    bundle untouched, on a name already present (without `replace`) or a bundle that does
    not verify."""
    root = Path(root)
    meta = root / BUNDLE_JSON
    load_bundle(root, verify_models=False)
    raw = json.loads(meta.read_text(encoding="utf-8"))
    if name in raw["cameras"] and not replace:
        raise InputError("camera already in the bundle", path=meta, field=f"cameras.{name}")
    raw["cameras"][name] = camera_entry(camera, T_cam_floor, pose_error_px)
    if metrics is not None:
        raw.setdefault("metrics", {}).setdefault("calibration", {})[name] = dict(metrics)
    raw["files"] = {f: sha256_file(root / f) for f in raw["files"]}
    try:
        spec = BundleSpec.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(err["msg"], path=meta, field=_field_name(err["loc"])) from None
    _geometry(root, spec)
    write_text(meta, json.dumps(raw, indent=2) + "\n")
    log.info("bundle %s: camera %s written", root, name)
    return load_bundle(root, verify_models=False)
