"""The camera file `nerfoot-camera/1`: what its writer writes, its loader reads; a bad
field is an InputError naming the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nerfoot.errors import InputError
from nerfoot.formats.camera_file import FORMAT, load_camera_json, write_camera_json
from nerfoot.geometry import Camera

CAMERA = Camera(640, 480, 381.4, 381.2, 319.1, 240.3, (-0.12, 0.03, 0.0, 0.0, 0.001), "opencv")


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "camera.json"
    written = write_camera_json(path, CAMERA, {"rms_px": 0.07})
    assert json.loads(path.read_text()) == written
    assert written["camera"] == CAMERA.to_dict() and written["format"] == FORMAT
    assert load_camera_json(path) == CAMERA


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        ({"format": "nerfoot-camera/0"}, "format"),
        ({"camera": {**CAMERA.to_dict(), "fx": -1.0}}, "camera.fx"),
        ({"camera": {**CAMERA.to_dict(), "dist": [0.1]}}, "camera.dist"),
        ({"camera": {**CAMERA.to_dict(), "model": "pinhole"}}, "camera.dist"),
        ({"lens": {}}, "lens"),
    ],
)
def test_bad_fields_are_named(tmp_path: Path, edit: dict[str, object], field: str) -> None:
    path = tmp_path / "camera.json"
    obj = write_camera_json(path, CAMERA)
    path.write_text(json.dumps({**obj, **edit}))
    with pytest.raises(InputError, match=f"camera.json: {field}"):
        load_camera_json(path)
