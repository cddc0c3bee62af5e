"""Boxes found from the clip alone (`trainer.capture.boxes`, `nerfoot boxes`) against the
simulator's truth: clean spins, people walking through, the tracker path, the command."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, load_capture, load_truth
from nerfoot.sim.capture import Placement, generate_capture
from trainer.capture.boxes import BoxesResult, find_boxes

pytestmark = pytest.mark.cpu

SMALL = Placement(width=320, height=240)
FRAMES = 60


def _truth_boxes(folder: Path) -> dict[int, Box]:
    truth = load_truth(folder)
    boxes = {i: Box.of_mask(truth.mask(i) > 0) for i in sorted(truth.poses)}
    return {i: b for i, b in boxes.items() if b is not None}


def _share_matching(result: BoxesResult, truth: dict[int, Box], frames: list[int]) -> float:
    """Share of `frames` whose found box has IoU >= 0.9 with the truth's."""
    hits = [i in result.boxes and result.boxes[i].iou(truth[i]) >= 0.9 for i in frames]
    return float(np.mean(hits))


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("boxes") / "clean"
    generate_capture(out, robot="husky", frames=FRAMES, seed=1, placement=SMALL)
    return out


@pytest.fixture(scope="module")
def walked(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("boxes") / "walked"
    generate_capture(out, robot="husky", frames=FRAMES, seed=1, placement=SMALL, walkers=2)
    return out


@pytest.mark.slow
def test_boxes_match_the_truth_on_a_clean_spin(clean: Path) -> None:
    result = find_boxes(load_capture(clean, boxes=False))
    truth = _truth_boxes(clean)
    assert result.method == "mog2"
    assert _share_matching(result, truth, sorted(truth)) >= 0.95
    assert len(result.flagged) <= 0.05 * FRAMES


@pytest.mark.slow
def test_every_frame_with_a_walker_in_view_is_flagged(walked: Path) -> None:
    result = find_boxes(load_capture(walked, boxes=False))
    seen = json.loads((walked / "truth" / "walkers.json").read_text())
    visible = [w["frame"] for w in seen if w["walker_px"] > 0]
    clear = [w["frame"] for w in seen if w["walker_px"] == 0]
    assert visible and clear
    assert all(i in result.flagged for i in visible)
    assert not set(result.boxes) & set(visible)
    truth = _truth_boxes(walked)
    print(f"clean frames flagged: {sum(i in result.flagged for i in clear)} of {len(clear)}")
    assert _share_matching(result, truth, clear) >= 0.9


@pytest.mark.slow
def test_a_first_box_is_tracked(clean: Path) -> None:
    truth = _truth_boxes(clean)
    result = find_boxes(load_capture(clean, boxes=False), first_box=truth[0])
    assert result.method == "mog2+mil"
    assert _share_matching(result, truth, sorted(truth)) >= 0.9


def test_a_first_box_outside_the_image_is_bad_input(clean: Path) -> None:
    frames = (f for _, f in load_capture(clean, boxes=False).read_frames())
    with pytest.raises(InputError, match="--box"):
        find_boxes(frames, first_box=Box(300.0, 200.0, 400.0, 260.0))
    assert main(["boxes", str(clean), "--box", "300,200,400,260"]) == 2


def test_the_loader_refuses_a_missing_boxes_csv_unless_asked(clean: Path, tmp_path: Path) -> None:
    folder = tmp_path / "c"
    shutil.copytree(clean, folder)
    (folder / "boxes.csv").unlink()
    with pytest.raises(InputError, match=r"boxes\.csv"):
        load_capture(folder)
    assert load_capture(folder, boxes=False).boxes == {}


@pytest.mark.slow
def test_nerfoot_boxes_writes_boxes_the_loader_accepts(
    clean: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "c"
    shutil.copytree(clean, folder)
    (folder / "boxes.csv").write_text("frame,x1,y1,x2,y2\n")
    assert main(["boxes", str(folder), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((folder / "boxes.json").read_text())
    assert printed == {"capture": str(folder), **written}  # the file holds no path
    assert written["method"] == "mog2" and written["frames"] == FRAMES
    cap = load_capture(folder)
    assert len(cap.boxes) == written["frames_boxed"] >= 0.95 * FRAMES
    with pytest.raises(SystemExit) as bad:
        main(["boxes", str(folder), "--box", "1,2,3"])
    assert bad.value.code == 2
