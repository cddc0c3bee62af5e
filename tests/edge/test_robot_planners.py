"""Config to planner: drivable floors from polygons and mask images, planner parameters."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Polygon

from edge_runtime.config import CameraConfig, PlannerConfig
from edge_runtime.robot_planners import build_floor, planner_params
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle
from tests.edge.conftest import FLOOR

pytestmark = pytest.mark.gateway


def _camera(floor: dict[str, object]) -> CameraConfig:
    return CameraConfig.model_validate(
        {"source": "x", "calibration": "cam0", "robots": ["r1"], "floor": floor}
    )


def test_floor_from_polygons(bundle: Bundle) -> None:
    floor = build_floor(_camera({"polygons": [FLOOR]}), bundle.camera("cam0"))
    assert floor.region.area == pytest.approx(Polygon(FLOOR).area, rel=1e-6)


def test_floor_from_a_floor_frame_mask(tmp_path: Path, bundle: Bundle) -> None:
    mask = np.zeros((100, 150), np.uint8)
    mask[:, :] = 255  # 150 x 100 px at 2 cm: 3 m x 2 m
    cv2.imwrite(str(tmp_path / "floor.png"), mask)
    cfg = _camera(
        {"mask": str(tmp_path / "floor.png"), "mask_frame": "floor", "mask_origin": (-0.5, -1.0)}
    )
    floor = build_floor(cfg, bundle.camera("cam0"))
    assert floor.region.area == pytest.approx(3.0 * 2.0, rel=0.03)


def test_floor_from_a_mask_over_the_image(
    tmp_path: Path, bundle: Bundle, scene: SyntheticScene
) -> None:
    grey = np.all(scene.render([]) == (128, 128, 128), axis=2)  # the painted drivable floor
    cv2.imwrite(str(tmp_path / "drawn.png"), grey.astype(np.uint8) * 255)
    floor = build_floor(_camera({"mask": str(tmp_path / "drawn.png")}), bundle.camera("cam0"))
    truth = Polygon(FLOOR)
    assert floor.region.symmetric_difference(truth).area < 0.03 * truth.area


def test_planner_params_from_config() -> None:
    params = planner_params(PlannerConfig(footprint="box", options={"w_clearance": 0.5}), 10.0)
    assert params.footprint == "box" and params.period_s == pytest.approx(0.1)
    assert params.w_clearance == 0.5
    with pytest.raises(InputError, match=r"planner\.options"):
        planner_params(PlannerConfig(options={"nope": 1}), 15.0)
