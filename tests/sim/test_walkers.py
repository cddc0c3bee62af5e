"""People walking through a simulated capture (`sim capture --walker N`)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from nerfoot.sim.capture import Placement, generate_capture
from nerfoot.sim.walkers import HEIGHT_M, plan_walks

pytestmark = pytest.mark.cpu

SMALL = Placement(width=160, height=120)
FRAMES = 40


def _mask(folder: Path, frame: int) -> np.ndarray:
    return cv2.imread(str(folder / "truth" / "masks" / f"{frame:06d}.png"), cv2.IMREAD_GRAYSCALE)


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("walkers")
    plain, walked = root / "plain", root / "walked"
    generate_capture(plain, robot="husky", frames=FRAMES, seed=1, placement=SMALL)
    generate_capture(walked, robot="husky", frames=FRAMES, seed=1, placement=SMALL, walkers=1)
    return plain, walked


def test_walkers_leave_the_rest_of_the_capture_alone(pair: tuple[Path, Path]) -> None:
    plain, walked = pair
    assert not (plain / "truth" / "walkers.json").exists()
    for name in ("poses.json", "camera.json", "footprint.json"):
        assert (plain / "truth" / name).read_bytes() == (walked / "truth" / name).read_bytes()
    seen = json.loads((walked / "truth" / "walkers.json").read_text())
    assert [w["frame"] for w in seen] == list(range(FRAMES))
    for w in seen:
        same = np.array_equal(_mask(plain, w["frame"]), _mask(walked, w["frame"]))
        assert same == (w["robot_hidden_px"] == 0)
        if w["robot_hidden_px"]:
            lost = (_mask(plain, w["frame"]) > 0).sum() - (_mask(walked, w["frame"]) > 0).sum()
            assert lost == w["robot_hidden_px"]


def test_walkers_pass_near_and_far_during_parts_of_the_clip(pair: tuple[Path, Path]) -> None:
    _, walked = pair
    seen = json.loads((walked / "truth" / "walkers.json").read_text())
    visible = [w["walker_px"] > 0 for w in seen]
    assert any(visible) and not all(visible)
    rng = np.random.default_rng(7)
    walks = plan_walks(
        rng, 4, frames=150, fps=10.0, camera_xy=(2.1, 1.2), spot_xy=(0, 0), hfov_deg=70.0
    )
    distances = [np.linalg.norm(np.add(w.start, w.end) / 2 - (2.1, 1.2)) for w in walks]
    near, far = distances[0::2], distances[1::2]
    assert max(near) < 2.42 * 1.4 and min(far) > 2.42 + 1.4
    assert all(w.last > w.first and w.pose(w.first - 1) is None for w in walks)
    assert pytest.approx(1.7) == HEIGHT_M
