"""`nerfoot demo` makes a capture, an evaluation set and a contact sheet, and says so."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from nerfoot.cli import main
from nerfoot.formats.capture import load_capture
from nerfoot.formats.evalset import load_evalset


def test_demo_makes_what_it_says(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "4", "--count", "2", "--no-train"]) == 0
    said = capsys.readouterr().out
    assert "capture/" in said and "evalset/" in said and "contact_sheet.png" in said
    assert load_capture(out / "capture").frame_count == 4
    assert len(load_evalset(out / "evalset")) == 2
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    assert sheet is not None and sheet.shape == (480, 1280, 3)
