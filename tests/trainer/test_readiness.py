"""`nerfoot check-capture`'s verdicts on simulated captures: a good spin passes; half a
turn and a shaking camera fail with their reasons; the contact sheet is written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.formats.capture import load_capture, write_capture_json
from nerfoot.sim.capture import Placement, generate_capture
from trainer.capture.readiness import MAX_SHAKE_PX, MIN_TURNS

pytestmark = pytest.mark.cpu

SMALL = Placement(width=320, height=240)
FRAMES = 80
"""At one turn 4.5 deg a frame: fine enough for the turn estimate (docs/capture-record.md)."""


@pytest.fixture(scope="module")
def captures(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("readiness")
    generate_capture(root / "good", frames=FRAMES, spins=1.0, seed=4, placement=SMALL)
    generate_capture(root / "half", frames=FRAMES // 2, spins=0.5, seed=4, placement=SMALL)
    return {"good": root / "good", "half": root / "half", "root": root}


def _check(capture: Path, *extra: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, dict]:  # type: ignore[type-arg]
    status = main(["check-capture", str(capture), "--json", *extra])
    out, err = capsys.readouterr()
    summary = json.loads(out)
    summary["stderr"] = err
    return status, summary


def test_a_good_spin_passes_and_writes_its_sheet(
    captures: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    status, summary = _check(captures["good"], capsys=capsys)
    assert status == 0, summary["verdicts"]
    assert summary["ok"] is True and summary["frames"] == FRAMES  # the old keys stay
    turns = summary["verdicts"]["turns"]
    # exactly one turn, as `sim capture` makes by default: its end steps onto its start
    assert turns["threshold"] == MIN_TURNS and turns["value"] == pytest.approx(
        1 - 1 / FRAMES, abs=1e-3
    )
    assert set(summary["verdicts"]) == {
        "turns", "blur", "exposure", "robot_size_px", "box_jumps", "missing_boxes",
        "camera_shake_px", "scale",
    }  # fmt: skip
    assert all(
        {"value", "threshold", "ok", "reason"} == set(v) for v in summary["verdicts"].values()
    )
    sheet = cv2.imread(str(captures["good"] / "check.png"))
    assert sheet is not None and sheet.shape[1] == 4 * 320 and sheet.shape[0] > 4 * 240


def test_half_a_turn_fails_on_the_turn(
    captures: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, summary = _check(captures["half"], "--sheet", str(tmp_path / "s.png"), capsys=capsys)
    assert status == 1 and summary["ok"] is False
    turns = summary["verdicts"]["turns"]
    assert turns["ok"] is False and "under a full turn" in turns["reason"]
    assert "turns: no frame returns" in summary["stderr"]
    assert (tmp_path / "s.png").is_file()


def test_a_shaking_camera_fails_on_the_shake(
    captures: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """The good capture's frames shifted by up to 4 px at random, as numbered JPEGs."""
    good = load_capture(captures["good"])
    shaky = captures["root"] / "shaky"
    (shaky / "frames").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i, img in good.read_frames():
        dx, dy = rng.uniform(-4.0, 4.0, 2) if i else (0.0, 0.0)
        moved = cv2.warpAffine(
            img, np.float32([[1, 0, dx], [0, 1, dy]]), (320, 240), borderMode=cv2.BORDER_REFLECT
        )
        cv2.imwrite(str(shaky / "frames" / f"{i:06d}.jpg"), moved, [cv2.IMWRITE_JPEG_QUALITY, 95])
    shutil.copy(captures["good"] / "boxes.csv", shaky / "boxes.csv")
    write_capture_json(shaky, good.camera, good.fps, frames="frames/%06d.jpg", camera_height_m=2.5)
    status, summary = _check(shaky, capsys=capsys)
    assert status == 1
    shake = summary["verdicts"]["camera_shake_px"]
    assert shake["ok"] is False and shake["value"] > 2.0 * MAX_SHAKE_PX
    assert "camera_shake_px" in summary["stderr"]
    assert summary["verdicts"]["turns"]["ok"] is True  # only the shake is at fault


def test_a_malformed_capture_is_still_exit_2(
    captures: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(captures["half"], bad)
    (bad / "boxes.csv").write_text("frame,x1,y1,x2,y2\n")
    assert main(["check-capture", str(bad)]) == 2
    assert "boxes.csv: rows: no boxes" in capsys.readouterr().err
