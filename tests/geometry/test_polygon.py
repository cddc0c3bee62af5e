"""Footprint polygons, rasterisation and the SPEC mask metrics."""

import cv2
import numpy as np
import pytest

from nerfoot.geometry import Camera, Footprint, Pose2D, ccr, has_footprint, look_at, mask_iou
from nerfoot.geometry.polygon import footprint_mask, rasterize

pytestmark = pytest.mark.gateway


def test_footprint_orients_ccw_and_rejects_bad() -> None:
    cw = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], dtype=float)
    fp = Footprint(cw)
    assert fp.shapely().exterior.is_ccw
    assert fp.area == pytest.approx(1.0)
    with pytest.raises(ValueError):
        Footprint(np.array([[0, 0], [1, 1], [1, 0], [0, 1]], dtype=float))
    with pytest.raises(ValueError):
        Footprint(np.array([[0, 0], [1, 1]], dtype=float))


def test_pose_and_iou() -> None:
    fp = Footprint.rectangle(-0.5, 0.5, -0.3, 0.3)
    moved = Footprint(fp.at(Pose2D(0.5, 0.0, 0.0)))
    assert fp.iou(moved) == pytest.approx(0.5 * 0.6 / (1.5 * 0.6))
    rotated = Footprint(fp.at(Pose2D(0.0, 0.0, np.pi)))
    assert fp.iou(rotated) == pytest.approx(1.0)
    assert fp.hausdorff(moved) == pytest.approx(0.5)
    assert Footprint(np.array([[0, 0], [2, 0], [1, 1]], float)).bounding_box().area == 2.0


def test_rasterize_matches_cv2_fill_on_integer_vertices() -> None:
    pts = np.array([[10, 10], [50, 12], [40, 40], [12, 30]], dtype=float)
    ref = np.zeros((60, 60), np.uint8)
    cv2.fillPoly(ref, [pts.astype(np.int32).reshape(-1, 1, 2)], 255)
    np.testing.assert_array_equal(rasterize(pts, 60, 60), ref)


def test_rasterized_area_matches_polygon_area() -> None:
    # straight down from 3 m, one pixel covers (3 / f)^2 square metres of floor
    cam = Camera(640, 480, 450, 450, 319.5, 239.5)
    T = look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0))
    fp = Footprint.rectangle(-0.5, 0.5, -0.35, 0.35)
    mask = footprint_mask(fp, Pose2D(0.1, 0.2, 0.3), cam, T)
    assert (mask > 0).sum() * (3.0 / 450) ** 2 == pytest.approx(fp.area, rel=0.02)


def test_mask_metrics() -> None:
    g = np.zeros((100, 100), np.uint8)
    g[20:60, 20:60] = 255
    p = np.zeros_like(g)
    p[40:80, 20:60] = 255
    assert ccr(g, g) == pytest.approx(1.0)
    assert ccr(p, g) == pytest.approx(800 / 1600)
    assert mask_iou(p, g) == pytest.approx(800 / 2400)
    assert ccr(np.zeros_like(g), g) == 0.0
    assert has_footprint(g)
    tiny = np.zeros_like(g)
    tiny[0, 0] = tiny[50, 50] = 1
    assert not has_footprint(tiny)
    assert not has_footprint(np.zeros_like(g))


def test_close_gaps_closes_slits_and_keeps_wide_notches() -> None:
    from nerfoot.geometry.polygon import close_gaps

    mask = np.zeros((60, 80), bool)
    mask[10:50, 0:70] = True
    mask[10:40, 30:33] = False  # a 3-pixel slit from the edge
    mask[30:50, 50:62] = False  # a 12-pixel notch
    closed = close_gaps(mask, 5.0)
    assert closed[13:40, 30:33].all()  # slit closed (its mouth stays rounded)
    assert not closed[32:50, 52:60].any()  # the notch stays (its corners may round a little)
    assert closed[mask].all() and closed[:, 0].sum() == 40  # never removes, border kept
