"""Stage footprint: outlines that never cut inward, and `nerfoot eval footprint`."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from nerfoot.cli import main
from nerfoot.geometry import Footprint, look_at
from nerfoot.geometry.polygon import close_gaps
from nerfoot.geometry.transforms import make_transform, rot_z
from trainer.footprint.evaluate import best_heading, closed_recesses, excess_m

pytestmark = pytest.mark.gateway


def _cells(mask: np.ndarray, origin: tuple[float, float], cell: float) -> shapely.Geometry:
    rows, cols = np.nonzero(mask)
    xc, yc = origin[0] - rows * cell, origin[1] - cols * cell
    h = cell / 2
    return shapely.union_all(shapely.box(xc - h, yc - h, xc + h, yc + h)).buffer(1e-7)


@pytest.mark.parametrize("angle", [0.0, 17.0])
def test_outline_covers_every_cell_and_stays_close(angle: float) -> None:
    pytest.importorskip("torch")
    from trainer.footprint.extract import FootprintSettings, outline

    cell = 0.005
    solid = np.zeros((160, 200), np.uint8)
    box = cv2.boxPoints(((100, 80), (150, 100), angle)).astype(np.int32)
    cv2.fillPoly(solid, [box], 1)
    solid[15:35, 50:65] = 1  # a wheel sticking out
    solid[75:85, 90:110] = 0  # a hole: filled by the outer contour
    settings = FootprintSettings(cell_m=cell, simplify_m=0.005)
    origin = (0.5, 0.4)
    poly = outline(close_gaps(solid, settings.gap_m / cell), origin, settings)
    cells = _cells(solid > 0, origin, cell)
    assert poly.is_valid and poly.buffer(1e-9).covers(cells)
    parts = getattr(cells, "geoms", [cells])
    filled = shapely.Polygon(max(parts, key=lambda p: p.area).exterior)
    assert shapely.hausdorff_distance(poly.exterior, filled.exterior) < 0.015
    assert poly.area < filled.area * 1.05
    assert len(poly.exterior.coords) < 60


def test_simplify_outward_covers_and_stays_tight() -> None:
    pytest.importorskip("torch")
    from trainer.footprint.extract import simplify_outward

    rng = np.random.default_rng(0)
    angle = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    radius = 0.3 + 0.05 * np.sin(5 * angle) + rng.uniform(0, 0.004, angle.size)
    jagged = shapely.Polygon(np.stack([radius * np.cos(angle), radius * np.sin(angle)], 1))
    tol = 0.003
    out = simplify_outward(jagged, tol)
    assert out is not None and out.is_valid and out.buffer(1e-9).covers(jagged)
    assert len(out.exterior.coords) < 150
    assert shapely.hausdorff_distance(out.exterior, jagged.exterior) < 2 * tol
    grown = jagged.buffer(1.05 * tol, join_style="mitre").simplify(tol)
    assert out.area < grown.area  # tighter than growing by the tolerance first


def test_outline_closes_slits_and_keeps_wide_notches() -> None:
    """As the truth footprint: a 1.5 cm slit is closed, a 5 cm notch is floor and stays."""
    pytest.importorskip("torch")
    from trainer.footprint.extract import FootprintSettings, outline

    settings = FootprintSettings()
    cell, origin = settings.cell_m, (0.5, 0.4)
    solid = np.zeros((120, 160), bool)
    solid[10:110, 10:150] = True
    solid[10:60, 50:56] = False  # slit 1.5 cm wide, 12.5 cm deep
    solid[70:110, 90:110] = False  # notch 5 cm wide, 10 cm deep
    poly = outline(close_gaps(solid, settings.gap_m / cell), origin, settings)

    def at(row: float, col: float) -> shapely.Point:
        return shapely.Point(origin[0] - row * cell, origin[1] - col * cell)

    assert poly.contains(at(15, 52.5)) and poly.contains(at(58, 52.5))
    assert not poly.buffer(0.006).contains(at(95, 99.5))


def test_best_heading_finds_a_turn() -> None:
    truth = Footprint.rectangle(-0.5, 0.4, -0.3, 0.3)
    c, s = np.cos(0.5), np.sin(0.5)
    turned = Footprint(truth.points @ np.array([[c, -s], [s, c]]).T)
    aligned, angle = best_heading(turned, truth)
    assert aligned.iou(truth) > 0.995
    assert angle == pytest.approx(360.0 - np.degrees(0.5), abs=0.2)


def _truth(root: Path, footprint: Footprint, T_cam_floor: np.ndarray, facing: bool) -> None:
    (root / "truth" / "masks").mkdir(parents=True)
    poses = []
    for i in range(12):
        yaw = 2 * np.pi * i / 12
        T = T_cam_floor @ make_transform(rot_z(yaw), np.zeros(3))
        poses.append({"frame": i, "yaw_rad": yaw, "T_cam_robot": T.tolist()})
    (root / "truth" / "poses.json").write_text(json.dumps(poses))
    fp = {"polygon_m": footprint.to_json(), "area_m2": footprint.area, "height_m": 0.4}
    (root / "truth" / "footprint.json").write_text(json.dumps(fp))
    cam = {"K": np.eye(3).tolist(), "T_cam_world": T_cam_floor.tolist()}
    (root / "truth" / "camera.json").write_text(json.dumps(cam))
    capture = {"facing_camera_frame": 3} if facing else {}
    (root / "capture.json").write_text(json.dumps(capture))


def test_excess_ignores_a_recess_no_camera_sees_into() -> None:
    # A robot whose two wheels leave a 4 cm slot between them, 10 cm deep.
    body = Footprint.rectangle(-0.5, 0.5, -0.3, 0.3).shapely()
    slot = Footprint.rectangle(0.4, 0.5, -0.02, 0.02).shapely()
    truth = Footprint(np.asarray(body.difference(slot).exterior.coords)[:-1])
    spanning = Footprint.rectangle(-0.5, 0.5, -0.3, 0.3)
    assert excess_m(spanning, truth) == pytest.approx(0.0, abs=1e-6)
    wide = Footprint(
        np.asarray(
            body.difference(Footprint.rectangle(0.4, 0.5, -0.04, 0.04).shapely()).exterior.coords
        )[:-1]
    )
    assert excess_m(spanning, wide) == pytest.approx(0.04, abs=1e-3)  # an 8 cm notch counts
    assert closed_recesses(truth).area == pytest.approx(body.area, rel=1e-6)


def test_eval_footprint_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth_fp = Footprint.rectangle(-0.5, 0.5, -0.35, 0.35)
    T_cf = look_at([2.4, 0.0, 2.5], [0.0, 0.0, 0.2])
    _truth(tmp_path / "cap", truth_fp, T_cf, facing=True)
    work = tmp_path / "work"
    work.mkdir()
    grown = Footprint.rectangle(-0.51, 0.51, -0.36, 0.36)
    fp = {"polygon_m": grown.to_json(), "height_m": 0.41}
    (work / "footprint.json").write_text(json.dumps(fp))
    tilted = make_transform(rot_z(0.0), [0.0, 0.0, 0.05]) @ T_cf  # camera 5 cm off in depth
    poses = [
        {"frame": i, "T_cam_robot": (tilted @ make_transform(rot_z(i), np.zeros(3))).tolist()}
        for i in range(6)
    ]
    (work / "poses.json").write_text(json.dumps(poses))
    assert main(["eval", "footprint", str(work), str(tmp_path / "cap"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["iou"] == pytest.approx(1.0 * 1.0 * 0.7 / (1.02 * 0.72), rel=1e-6)
    assert out["hausdorff_m"] == pytest.approx(0.01 * np.sqrt(2), abs=1e-9)  # at a corner
    assert out["area_error_pct"] > 0 and out["covers_truth_pct"] == pytest.approx(100.0)
    assert out["truth_outside_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert out["excess_m"] == pytest.approx(0.01 * np.sqrt(2), abs=1e-6)  # the corner again
    assert out["uncovered_truth_pct"] == pytest.approx(0.0, abs=1e-9)
    assert out["height_error_m"] == pytest.approx(0.01)
    assert abs(out["camera_height_error_m"]) > 0.01
    assert abs(out["camera_tilt_error_deg"]) < 1e-6
    (work / "footprint.json").write_text("{}")
    assert main(["eval", "footprint", str(work), str(tmp_path / "cap"), "--json"]) == 2
