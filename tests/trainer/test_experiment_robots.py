"""`nerfoot experiment robots`: generated robots through the trainer, judged per target,
held-out seeds reported apart, and a finished robot not run again."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nerfoot.cli import main
from trainer.experiments.robots import HELD_OUT_FROM, TARGETS, placement_for

pytestmark = [pytest.mark.slow, pytest.mark.cpu]


def test_rows_per_robot_with_the_held_out_seed_apart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "robots"
    args = ["experiment", "robots", "--count", "1", "--until", "masks", "--frames", "16"]
    assert main([*args, "--seed", "3", "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (row,) = report["rows"]
    assert row["set"] == "tuning" and row["seed"] == 3
    assert 0.5 < row["figures"]["mask_iou_mean"] <= 1.0
    assert row["passes"]["masks"] is not None
    assert all(row["passes"][t.name] is None for t in TARGETS if t.name != "masks")
    assert report["sets"]["tuning"]["robots"] == 1
    assert "| 3 | tuning |" in (out / "table.md").read_text()

    # a robot with a row is not run again: its capture may go, the row stays
    row_file = out / "robot-3" / "row.json"
    before = row_file.read_bytes()
    assert main([*args, "--seed", "3", "--out", str(out), "--json"]) == 0
    assert row_file.read_bytes() == before
    capsys.readouterr()

    held = HELD_OUT_FROM + 7
    assert main([*args, "--seed", str(held), "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rows"][0]["set"] == "held-out" and set(report["sets"]) == {"held-out"}


def test_cameras_vary_with_the_seed() -> None:
    places = {(placement_for(s).height_m, placement_for(s).distance_m) for s in range(10)}
    assert len(places) == 10
    assert placement_for(4) == placement_for(4)
