"""The calibration capture `nerfoot-capture/1`: one loader (validating) and one writer.

`load_capture` checks everything up front (capture.json, the video or frames, boxes.csv)
and raises `InputError(path=file, field=...)` on the first problem, so a later stage never
meets a half-valid capture. `load_truth` reads the simulator's `truth/` folder, which the
trainer never reads but evaluations do.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from nerfoot.atomic import write_json, write_text
from nerfoot.errors import InputError
from nerfoot.geometry import Camera, Footprint
from nerfoot.geometry.types import Mat3, Mat4

log = logging.getLogger(__name__)

FORMAT = "nerfoot-capture/1"
CAPTURE_JSON = "capture.json"
BOXES_HEADER = ("frame", "x1", "y1", "x2", "y2")
BOX_SLACK_PX = 1.0
"""A box corner may lie this far outside the image's pixel extent (detector rounding)."""

_PATTERN = re.compile(r"%0?\d*d")

Image = npt.NDArray[np.uint8]
_M = TypeVar("_M", bound=BaseModel)


@dataclass(frozen=True)
class Box:
    """A robot bounding box in pixels: (x1, y1) top-left, (x2, y2) bottom-right corner."""

    x1: float
    y1: float
    x2: float
    y2: float

    @property
    def width(self) -> float:
        """Box width in pixels."""
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        """Box height in pixels."""
        return self.y2 - self.y1

    @property
    def center(self) -> tuple[float, float]:
        """Box centre (u, v) in pixels."""
        return (self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0

    def as_array(self) -> npt.NDArray[np.float64]:
        """`[x1, y1, x2, y2]`."""
        return np.array([self.x1, self.y1, self.x2, self.y2])

    def iou(self, other: Box) -> float:
        """Intersection over union of the two boxes' areas (0 when they do not overlap)."""
        w = max(0.0, min(self.x2, other.x2) - max(self.x1, other.x1))
        h = max(0.0, min(self.y2, other.y2) - max(self.y1, other.y1))
        inter = w * h
        union = self.width * self.height + other.width * other.height - inter
        return inter / union if union > 0 else 0.0

    @classmethod
    def of_mask(cls, mask: npt.NDArray[np.bool_]) -> Box | None:
        """The box around a mask's pixels, their outer edges (a pixel spans its centre
        ± 0.5), or None for an empty mask."""
        ys, xs = np.nonzero(mask)
        if len(xs) == 0:
            return None
        return cls(
            float(xs.min()) - 0.5,
            float(ys.min()) - 0.5,
            float(xs.max()) + 0.5,
            float(ys.max()) + 0.5,
        )


class _CameraModel(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: Literal["pinhole", "opencv"]
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0, allow_inf_nan=False)
    fy: float = Field(gt=0, allow_inf_nan=False)
    cx: float = Field(allow_inf_nan=False)
    cy: float = Field(allow_inf_nan=False)
    dist: list[float] = Field(default_factory=lambda: [0.0] * 5)

    @field_validator("dist")
    @classmethod
    def _five(cls, v: list[float]) -> list[float]:
        if len(v) != 5 or not all(math.isfinite(x) for x in v):
            raise ValueError("must be 5 finite numbers: k1, k2, p1, p2, k3")
        return v


class _ScaleModel(BaseModel):
    model_config = ConfigDict(extra="forbid")

    camera_height_m: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    robot_length_m: float | None = Field(default=None, gt=0, allow_inf_nan=False)


class _CaptureModel(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format: str
    camera: _CameraModel
    fps: float = Field(gt=0, allow_inf_nan=False)
    video: str | None = None
    frames: str | None = None
    boxes: str
    scale: _ScaleModel
    facing_camera_frame: int | None = Field(default=None, ge=0)


@dataclass(frozen=True, eq=False)
class Capture:
    """A validated calibration capture: camera, frames, boxes and metric scale."""

    root: Path
    name: str
    camera: Camera
    fps: float
    frame_count: int
    boxes: dict[int, Box]
    camera_height_m: float | None
    robot_length_m: float | None
    facing_camera_frame: int | None
    video: Path | None
    frames_pattern: str | None
    boxes_file: str = "boxes.csv"
    """boxes.csv's name in the folder, as capture.json's `boxes` gives it."""

    def read_frames(self) -> Iterator[tuple[int, Image]]:
        """Every frame in order as `(index, BGR uint8 image)`."""
        if self.frame_count == 0:
            return
        if self.video is not None:
            yield from _iter_video(self.video, self.frame_count)
            return
        assert self.frames_pattern is not None
        for i in range(self.frame_count):
            path = self.root / (self.frames_pattern % i)
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is None:
                raise InputError("cannot read image", path=path)
            yield i, np.asarray(img, dtype=np.uint8)

    def load_frames(self) -> npt.NDArray[np.uint8]:
        """All frames as one (N, H, W, 3) BGR uint8 array."""
        out = np.empty((self.frame_count, self.camera.height, self.camera.width, 3), np.uint8)
        for i, img in self.read_frames():
            out[i] = img
        return out


def _iter_video(path: Path, limit: int | None = None) -> Iterator[tuple[int, Image]]:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError("OpenCV cannot open this video", path=path)
        i = 0
        while limit is None or i < limit:
            ok, img = cap.read()
            if not ok:
                break
            yield i, np.asarray(img, dtype=np.uint8)
            i += 1
    finally:
        cap.release()


def read_json(path: Path) -> Any:
    """Parse a JSON file; InputError names the file when it is missing or malformed."""
    if not path.is_file():
        raise InputError("file is missing", path=path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc})", path=path) from None


def parse_format_json(path: Path, fmt: str, model: type[_M]) -> _M:
    """A JSON object file of format `fmt` (its `format` field), validated by `model`;
    InputError names the file and the first field at fault."""
    obj = read_json(path)
    if not isinstance(obj, dict):
        raise InputError("must be a JSON object", path=path)
    if obj.get("format") != fmt:
        raise InputError(
            f"unknown format {obj.get('format')!r}, expected {fmt!r}", path=path, field="format"
        )
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path=path) from None


def _parse_capture_json(path: Path) -> _CaptureModel:
    model = parse_format_json(path, FORMAT, _CaptureModel)
    _check_pinhole(model.camera, path, "camera")
    if (model.video is None) == (model.frames is None):
        raise InputError("give exactly one of 'video' or 'frames'", path=path, field="video")
    s = model.scale
    if (s.camera_height_m is None) == (s.robot_length_m is None):
        raise InputError(
            "give exactly one of camera_height_m or robot_length_m", path=path, field="scale"
        )
    return model


def _check_pinhole(c: _CameraModel, path: Path, field: str) -> None:
    if c.model == "pinhole" and any(c.dist):
        raise InputError("a pinhole camera has no distortion", path=path, field=f"{field}.dist")


def _to_camera(c: _CameraModel) -> Camera:
    return Camera(
        width=c.width,
        height=c.height,
        fx=c.fx,
        fy=c.fy,
        cx=c.cx,
        cy=c.cy,
        dist=(c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]),
        model=c.model,
    )


def parse_camera(obj: Any, path: Path, field: str = "camera") -> Camera:
    """A capture.json-style `camera` object, validated; InputError names `field.sub`."""
    try:
        c = _CameraModel.model_validate(obj)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path=path, prefix=field) from None
    _check_pinhole(c, path, field)
    return _to_camera(c)


def _count_video(path: Path, camera: Camera, json_path: Path) -> int:
    """Frames in the video, counted by decoding (container frame counts are unreliable)."""
    if not path.is_file():
        raise InputError("video file is missing", path=path)
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError("OpenCV cannot open this video", path=path)
        ok, first = cap.read()
        if not ok:
            raise InputError("video has no frames", path=path)
        _check_size(first, camera, path, json_path)
        n = 1
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def _check_size(img: npt.NDArray[Any], camera: Camera, path: Path, json_path: Path) -> None:
    h, w = img.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise InputError(
            f"frames are {w}x{h} but camera is {camera.width}x{camera.height} ({path.name})",
            path=json_path,
            field="camera.width",
        )


def _count_frames(root: Path, pattern: str, camera: Camera, json_path: Path) -> int:
    if len(_PATTERN.findall(pattern)) != 1:
        raise InputError(
            f"{pattern!r} needs exactly one integer directive such as %06d",
            path=json_path,
            field="frames",
        )
    n = 0
    while (root / (pattern % n)).is_file():
        n += 1
    if n == 0:
        raise InputError(
            f"no file {pattern % 0!r} (frames start at 0)", path=json_path, field="frames"
        )
    first = cv2.imread(str(root / (pattern % 0)), cv2.IMREAD_COLOR)
    if first is None:
        raise InputError("cannot read image", path=root / (pattern % 0))
    _check_size(first, camera, root / (pattern % 0), json_path)
    return n


def _parse_number(text: str, path: Path, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"not a number: {text!r}", path=path, field=field) from None
    if not math.isfinite(value):
        raise InputError(f"not a finite number: {text!r}", path=path, field=field)
    return value


def _parse_boxes(path: Path, camera: Camera, frame_count: int) -> dict[int, Box]:
    if not path.is_file():
        raise InputError("file is missing", path=path)
    boxes: dict[int, Box] = {}
    with path.open(newline="", encoding="utf-8") as f:
        rows = csv.reader(f)
        header = next(rows, None)
        if header is None or tuple(h.strip() for h in header) != BOXES_HEADER:
            raise InputError(
                f"header must be {','.join(BOXES_HEADER)}, got {header!r}",
                path=path,
                field="header",
            )
        for line_no, row in enumerate(rows, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            frame, box = _parse_box_row(row, path, f"line {line_no}", camera, frame_count)
            if frame in boxes:
                raise InputError(
                    f"frame {frame} appears twice", path=path, field=f"line {line_no}.frame"
                )
            boxes[frame] = box
    if not boxes:
        raise InputError("no boxes", path=path, field="rows")
    return boxes


def _parse_box_row(
    row: list[str], path: Path, where: str, camera: Camera, frame_count: int
) -> tuple[int, Box]:
    """One boxes.csv row, checked against the image size and the frame count."""
    if len(row) != 5:
        raise InputError(f"expected 5 columns, got {len(row)}", path=path, field=where)
    try:
        frame = int(row[0])
    except ValueError:
        raise InputError(
            f"frame is not an integer: {row[0]!r}", path=path, field=f"{where}.frame"
        ) from None
    if not 0 <= frame < frame_count:
        raise InputError(
            f"frame {frame} is past the video's end ({frame_count} frames)",
            path=path,
            field=f"{where}.frame",
        )
    x1, y1, x2, y2 = (
        _parse_number(row[k], path, f"{where}.{BOXES_HEADER[k]}") for k in range(1, 5)
    )
    if not x1 < x2:
        raise InputError("box needs x1 < x2", path=path, field=f"{where}.x1")
    if not y1 < y2:
        raise InputError("box needs y1 < y2", path=path, field=f"{where}.y1")
    _check_inside(x1, x2, camera.width, path, f"{where}.x")
    _check_inside(y1, y2, camera.height, path, f"{where}.y")
    return frame, Box(x1, y1, x2, y2)


def _check_inside(lo: float, hi: float, size: int, path: Path, field: str) -> None:
    # The image spans [-0.5, size - 0.5]; allow a pixel of slack for detector rounding.
    if lo < -0.5 - BOX_SLACK_PX or hi > size - 0.5 + BOX_SLACK_PX:
        raise InputError(
            f"box [{lo:g}, {hi:g}] lies outside the image (0..{size})", path=path, field=field
        )


def load_capture(folder: str | Path, *, boxes: bool = True) -> Capture:
    """Load and validate a `nerfoot-capture/1` folder; `InputError` names the file and field.

    `boxes=False` leaves boxes.csv unread (it may be missing or empty) and the capture's
    `boxes` empty: for `nerfoot boxes`, which finds them from the frames.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError("capture folder is missing", path=root)
    json_path = root / CAPTURE_JSON
    model = _parse_capture_json(json_path)
    camera = _to_camera(model.camera)
    video = root / model.video if model.video is not None else None
    if video is not None:
        frame_count = _count_video(video, camera, json_path)
    else:
        assert model.frames is not None
        frame_count = _count_frames(root, model.frames, camera, json_path)
    if model.facing_camera_frame is not None and model.facing_camera_frame >= frame_count:
        raise InputError(
            f"frame {model.facing_camera_frame} is past the video's end ({frame_count} frames)",
            path=json_path,
            field="facing_camera_frame",
        )
    table = _parse_boxes(root / model.boxes, camera, frame_count) if boxes else {}
    log.debug("capture %s: %d frames, %d boxes", root, frame_count, len(table))
    return Capture(
        root=root,
        name=root.resolve().name,
        camera=camera,
        fps=model.fps,
        frame_count=frame_count,
        boxes=table,
        camera_height_m=model.scale.camera_height_m,
        robot_length_m=model.scale.robot_length_m,
        facing_camera_frame=model.facing_camera_frame,
        video=video,
        frames_pattern=model.frames,
        boxes_file=model.boxes,
    )


def write_capture_json(
    folder: str | Path,
    camera: Camera,
    fps: float,
    *,
    video: str | None = None,
    frames: str | None = None,
    boxes: str = "boxes.csv",
    camera_height_m: float | None = None,
    robot_length_m: float | None = None,
    facing_camera_frame: int | None = None,
) -> None:
    """Write `capture.json` (atomically); exactly one of video/frames and of the two scales."""
    if (video is None) == (frames is None):
        raise ValueError("give exactly one of video or frames")
    if (camera_height_m is None) == (robot_length_m is None):
        raise ValueError("give exactly one of camera_height_m or robot_length_m")
    obj: dict[str, Any] = {"format": FORMAT, "camera": camera.to_dict(), "fps": fps}
    obj.update({"video": video} if video is not None else {"frames": frames})
    obj["boxes"] = boxes
    obj["scale"] = (
        {"camera_height_m": camera_height_m}
        if camera_height_m is not None
        else {"robot_length_m": robot_length_m}
    )
    if facing_camera_frame is not None:
        obj["facing_camera_frame"] = facing_camera_frame
    write_json(Path(folder) / CAPTURE_JSON, obj)


def write_boxes(path: str | Path, boxes: Mapping[int, Box]) -> None:
    """Write boxes.csv (atomically), frames in order, 2 decimals."""
    lines = [",".join(BOXES_HEADER)]
    for frame in sorted(boxes):
        b = boxes[frame]
        lines.append(f"{frame},{b.x1:.2f},{b.y1:.2f},{b.x2:.2f},{b.y2:.2f}")
    write_text(path, "\n".join(lines) + "\n")


@dataclass(frozen=True, eq=False)
class CaptureTruth:
    """The simulator's ground truth of a capture (its `truth/` folder)."""

    root: Path
    poses: dict[int, Mat4]
    """T_cam_robot per frame."""
    yaw: dict[int, float]
    """Robot heading per frame, radians, in the capture's floor frame (0 at the first frame)."""
    footprint: Footprint
    K: Mat3
    T_cam_world: Mat4
    T_cam_floor: Mat4 | None
    """The camera over the capture's floor frame, where camera.json carries it."""

    def mask_path(self, frame: int) -> Path:
        """Where the silhouette of `frame` is stored."""
        return self.root / "masks" / f"{frame:06d}.png"

    def mask(self, frame: int) -> Image:
        """The exact robot silhouette of `frame`, uint8, 255 = robot."""
        path = self.mask_path(frame)
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError("mask is missing or unreadable", path=path)
        return np.asarray(img, dtype=np.uint8)


def parse_matrix(
    value: Any, shape: tuple[int, int], path: Path, field: str
) -> npt.NDArray[np.float64]:
    """`value` as a finite float matrix of `shape`; InputError names `path` and `field`."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"not a {shape[0]}x{shape[1]} matrix", path=path, field=field) from None
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise InputError(f"not a finite {shape[0]}x{shape[1]} matrix", path=path, field=field)
    return m


def load_truth(folder: str | Path) -> CaptureTruth:
    """Read a capture's `truth/` folder (`folder` is the capture or its truth folder)."""
    root = Path(folder)
    if (root / "truth").is_dir():
        root = root / "truth"
    poses_path, fp_path, cam_path = (
        root / "poses.json",
        root / "footprint.json",
        root / "camera.json",
    )
    poses_obj = read_json(poses_path)
    if not isinstance(poses_obj, list):
        raise InputError("must be a JSON list", path=poses_path)
    poses: dict[int, Mat4] = {}
    yaw: dict[int, float] = {}
    for i, item in enumerate(poses_obj):
        try:
            frame = int(item["frame"])
            yaw[frame] = float(item["yaw_rad"])
        except (KeyError, TypeError, ValueError):
            raise InputError("needs frame and yaw_rad", path=poses_path, field=f"[{i}]") from None
        poses[frame] = parse_matrix(
            item.get("T_cam_robot"), (4, 4), poses_path, f"[{i}].T_cam_robot"
        )
    fp_obj = read_json(fp_path)
    try:
        footprint = Footprint.from_json(fp_obj["polygon_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"bad polygon ({exc})", path=fp_path, field="polygon_m") from None
    cam_obj = read_json(cam_path)
    if not isinstance(cam_obj, dict):
        raise InputError("must be a JSON object", path=cam_path)
    K = parse_matrix(cam_obj.get("K"), (3, 3), cam_path, "K")
    T_cam_world = parse_matrix(cam_obj.get("T_cam_world"), (4, 4), cam_path, "T_cam_world")
    T_cam_floor = (
        parse_matrix(cam_obj["T_cam_floor"], (4, 4), cam_path, "T_cam_floor")
        if "T_cam_floor" in cam_obj
        else None
    )
    return CaptureTruth(
        root=root,
        poses=poses,
        yaw=yaw,
        footprint=footprint,
        K=K,
        T_cam_world=T_cam_world,
        T_cam_floor=T_cam_floor,
    )
