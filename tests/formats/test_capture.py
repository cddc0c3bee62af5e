"""nerfoot-capture/1 loading: a valid capture loads; each malformed case is one line, exit 2."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, load_capture, write_boxes, write_capture_json
from nerfoot.geometry import Camera

pytestmark = pytest.mark.gateway

W, H, N = 64, 48, 8
CAMERA = Camera(W, H, 50.0, 50.0, 31.5, 23.5)


def _frames(n: int = N) -> list[np.ndarray]:
    return [np.full((H, W, 3), 20 * i, np.uint8) for i in range(n)]


def make_capture(root: Path, *, frames_folder: bool = False) -> Path:
    """A small valid capture: an mp4 (or a frames/ folder), boxes, capture.json."""
    root.mkdir(parents=True, exist_ok=True)
    if frames_folder:
        (root / "frames").mkdir()
        for i, img in enumerate(_frames()):
            cv2.imwrite(str(root / "frames" / f"{i:06d}.png"), img)
    else:
        writer = cv2.VideoWriter(
            str(root / "video.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, (W, H)
        )
        assert writer.isOpened()
        for img in _frames():
            writer.write(img)
        writer.release()
    write_capture_json(
        root,
        CAMERA,
        10.0,
        video=None if frames_folder else "video.mp4",
        frames="frames/%06d.png" if frames_folder else None,
        camera_height_m=2.5,
        facing_camera_frame=3,
    )
    write_boxes(root / "boxes.csv", {0: Box(1, 2, 30, 40), 5: Box(3.5, 4, 60, 47)})
    return root


@pytest.mark.parametrize("frames_folder", [False, True])
def test_valid_capture_loads(tmp_path: Path, frames_folder: bool) -> None:
    cap = load_capture(make_capture(tmp_path / "cap", frames_folder=frames_folder))
    assert cap.frame_count == N
    assert cap.camera == CAMERA
    assert cap.fps == 10.0
    assert cap.boxes == {0: Box(1, 2, 30, 40), 5: Box(3.5, 4, 60, 47)}
    assert cap.camera_height_m == 2.5 and cap.robot_length_m is None
    assert cap.facing_camera_frame == 3
    assert cap.name == "cap"
    frames = cap.load_frames()
    assert frames.shape == (N, H, W, 3) and frames.dtype == np.uint8
    assert [i for i, _ in cap.read_frames()] == list(range(N))
    assert abs(int(frames[4].mean()) - 80) <= 3


def _edit_json(**changes: object) -> Callable[[Path], None]:
    def edit(root: Path) -> None:
        obj = json.loads((root / "capture.json").read_text())
        for key, value in changes.items():
            target = obj
            *parents, leaf = key.split("__")
            for p in parents:
                target = target[p]
            if value is _DELETE:
                del target[leaf]
            else:
                target[leaf] = value
        (root / "capture.json").write_text(json.dumps(obj))

    return edit


_DELETE = object()


def _write(name: str, text: str) -> Callable[[Path], None]:
    def edit(root: Path) -> None:
        (root / name).write_text(text)

    return edit


def _remove(name: str) -> Callable[[Path], None]:
    def edit(root: Path) -> None:
        (root / name).unlink()

    return edit


BOXES = "frame,x1,y1,x2,y2\n"

# (case, edit, file named in the message, field named in the message, words of the reason)
CASES = [
    ("missing capture.json", _remove("capture.json"), "capture.json", None, "missing"),
    ("bad JSON", _write("capture.json", "{not json"), "capture.json", None, "not valid JSON"),
    ("unknown format", _edit_json(format="nerfoot-capture/9"), "capture.json", "format", "unknown"),
    ("missing fx", _edit_json(camera__fx=_DELETE), "capture.json", "camera.fx", "required"),
    ("negative fx", _edit_json(camera__fx=-3), "capture.json", "camera.fx", "greater than 0"),
    ("bad model", _edit_json(camera__model="fisheye"), "capture.json", "camera.model", "pinhole"),
    ("short dist", _edit_json(camera__dist=[0.1]), "capture.json", "camera.dist", "5 finite"),
    (
        "pinhole with dist",
        _edit_json(camera__dist=[0.1, 0, 0, 0, 0]),
        "capture.json",
        "camera.dist",
        "no distortion",
    ),
    ("zero fps", _edit_json(fps=0), "capture.json", "fps", "greater than 0"),
    (
        "typo field",
        _edit_json(facing_camera_frme=3),
        "capture.json",
        "facing_camera_frme",
        "not permitted",
    ),
    (
        "both scales",
        _edit_json(scale={"camera_height_m": 2.0, "robot_length_m": 1.0}),
        "capture.json",
        "scale",
        "exactly one",
    ),
    ("neither scale", _edit_json(scale={}), "capture.json", "scale", "exactly one"),
    ("no scale", _edit_json(scale=_DELETE), "capture.json", "scale", "required"),
    (
        "both video and frames",
        _edit_json(frames="f/%06d.png"),
        "capture.json",
        "video",
        "exactly one",
    ),
    ("missing video", _remove("video.mp4"), "video.mp4", None, "missing"),
    ("not a video", _write("video.mp4", "hello"), "video.mp4", None, "video"),
    (
        "wrong frame size",
        _edit_json(camera__width=80, camera__cx=39.5),
        "capture.json",
        "camera.width",
        "64x48",
    ),
    (
        "facing frame past end",
        _edit_json(facing_camera_frame=N),
        "capture.json",
        "facing_camera_frame",
        "past the video's end",
    ),
    ("missing boxes", _remove("boxes.csv"), "boxes.csv", None, "missing"),
    ("bad header", _write("boxes.csv", "f,a,b,c,d\n0,1,1,5,5\n"), "boxes.csv", "header", "header"),
    (
        "box outside the image",
        _write("boxes.csv", BOXES + "0,1,1,70,20\n"),
        "boxes.csv",
        "line 2.x",
        "outside the image",
    ),
    (
        "box above the image",
        _write("boxes.csv", BOXES + "0,1,-9,10,20\n"),
        "boxes.csv",
        "line 2.y",
        "outside the image",
    ),
    (
        "frame past the video's end",
        _write("boxes.csv", BOXES + "0,1,1,5,5\n8,1,1,5,5\n"),
        "boxes.csv",
        "line 3.frame",
        "past the video's end",
    ),
    (
        "duplicate frame",
        _write("boxes.csv", BOXES + "2,1,1,5,5\n2,1,1,5,5\n"),
        "boxes.csv",
        "line 3.frame",
        "twice",
    ),
    (
        "inverted box",
        _write("boxes.csv", BOXES + "2,9,1,5,5\n"),
        "boxes.csv",
        "line 2.x1",
        "x1 < x2",
    ),
    (
        "non-number",
        _write("boxes.csv", BOXES + "2,a,1,5,5\n"),
        "boxes.csv",
        "line 2.x1",
        "not a number",
    ),
    ("nan", _write("boxes.csv", BOXES + "2,nan,1,5,5\n"), "boxes.csv", "line 2.x1", "finite"),
    ("short row", _write("boxes.csv", BOXES + "2,1,1,5\n"), "boxes.csv", "line 2", "5 columns"),
    ("no boxes", _write("boxes.csv", BOXES), "boxes.csv", "rows", "no boxes"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_capture_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: tuple[Any, ...]
) -> None:
    _, edit, filename, field, reason = case
    root = make_capture(tmp_path / "cap")
    edit(root)
    with pytest.raises(InputError) as info:
        load_capture(root)
    assert Path(str(info.value.path)).name == filename
    assert info.value.field == field
    assert main(["check-capture", str(root)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert filename in lines[0]
    assert field is None or f": {field}:" in lines[0]
    assert reason in lines[0]


def test_missing_frames_pattern_files(tmp_path: Path) -> None:
    root = make_capture(tmp_path / "cap", frames_folder=True)
    _edit_json(frames="frames/%06d.jpg")(root)
    with pytest.raises(InputError, match=r"capture\.json: frames: no file"):
        load_capture(root)
    _edit_json(frames="frames/all.png")(root)
    with pytest.raises(InputError, match="one integer directive"):
        load_capture(root)


def test_missing_folder_and_a_valid_capture(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check-capture", str(tmp_path / "nowhere")]) == 2
    assert "capture folder is missing" in capsys.readouterr().err
    root = make_capture(tmp_path / "cap")
    # a valid capture (not exit 2), though 8 frames of noise are no spin to train on (exit 1)
    assert main(["check-capture", str(root), "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == N and summary["boxes"] == 2 and summary["ok"] is False
