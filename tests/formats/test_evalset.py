"""nerfoot-evalset/1: write, read back, and refuse a broken set with the file and field."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from nerfoot.errors import InputError
from nerfoot.formats.evalset import load_evalset, write_evalset
from nerfoot.geometry import Camera, look_at

pytestmark = pytest.mark.gateway

CAMERA = Camera(32, 24, 30.0, 30.0, 15.5, 11.5)
T = look_at((2.0, 0.0, 2.0), (0.0, 0.0, 0.0))


def _items(n: int) -> list[tuple[np.ndarray, np.ndarray, float, float, float]]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        image = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
        mask = np.zeros((24, 32), np.uint8)
        mask[5 + i : 10 + i, 4:20] = 255
        out.append((image, mask, 0.1 * i, -0.2 * i, 0.3 * i))
    return out


def test_roundtrip(tmp_path: Path) -> None:
    items = _items(3)
    assert write_evalset(tmp_path / "ev", CAMERA, T, items, robot={"name": "husky"}) == 3
    ev = load_evalset(tmp_path / "ev")
    assert len(ev) == 3 and ev.camera == CAMERA
    np.testing.assert_allclose(ev.T_cam_world, T)
    assert ev.meta["robot"] == {"name": "husky"}
    for (item, image, mask), (img0, mask0, x, y, yaw) in zip(ev, items, strict=True):
        np.testing.assert_array_equal(image, img0)
        np.testing.assert_array_equal(mask, mask0)
        assert (item.x, item.y, item.yaw_rad) == pytest.approx((x, y, yaw))


def test_nothing_half_written(tmp_path: Path) -> None:
    def broken() -> Iterator[tuple[np.ndarray, np.ndarray, float, float, float]]:
        yield _items(1)[0]
        raise RuntimeError("renderer died")

    with pytest.raises(RuntimeError):
        write_evalset(tmp_path / "ev", CAMERA, T, broken())
    assert not (tmp_path / "ev").exists()


def test_broken_sets_name_file_and_field(tmp_path: Path) -> None:
    write_evalset(tmp_path / "ev", CAMERA, T, _items(2))
    meta_path = tmp_path / "ev" / "meta.json"
    meta = json.loads(meta_path.read_text())
    (tmp_path / "ev" / "masks" / "0001.png").unlink()
    with pytest.raises(InputError, match=r"masks/0001\.png: file is missing"):
        load_evalset(tmp_path / "ev")
    meta["camera"]["fy"] = "wide"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"meta\.json: camera\.fy: "):
        load_evalset(tmp_path / "ev")
    meta_path.write_text("[")
    with pytest.raises(InputError, match=r"meta\.json: not valid JSON"):
        load_evalset(tmp_path / "ev")


def test_a_matrix_that_is_no_matrix_is_bad_input(tmp_path: Path) -> None:
    write_evalset(tmp_path / "ev", CAMERA, T, _items(1))
    meta_path = tmp_path / "ev" / "meta.json"
    meta = json.loads(meta_path.read_text())
    for bad in ("identity", [[1.0, 0.0], [0.0]], np.eye(3).tolist()):
        meta["T_cam_world"] = bad
        meta_path.write_text(json.dumps(meta))
        with pytest.raises(InputError, match=r"meta\.json: T_cam_world: not a"):
            load_evalset(tmp_path / "ev")
