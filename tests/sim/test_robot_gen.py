"""Generated robots: within issue 26's ranges, every kind of part drawn, the same bytes from
the same seed, and the footprint the simulator measures is the one designed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.sim.robot_gen import HEIGHT_M, LENGTH_M, design_robot, generate_robot
from nerfoot.sim.robots import robot_model

pytestmark = pytest.mark.cpu

SEEDS = range(60)


def test_robots_cover_the_ranges_and_every_kind_of_part() -> None:
    summaries = [design_robot(s).summary() for s in SEEDS]
    for s in summaries:
        assert LENGTH_M[0] - 1e-6 <= s["length_m"] <= LENGTH_M[1] + 1e-6, s
        assert HEIGHT_M[0] - 1e-6 <= s["height_m"] <= HEIGHT_M[1] + 1e-6, s
        assert 3 <= s["wheels_and_casters"] <= 6, s
    assert {s["body"] for s in summaries} == {"box", "cylinder"}
    assert {s["layout"] for s in summaries} == {"2+1", "2+2", "4", "6"}
    assert {s["wheels_outboard"] for s in summaries} == {True, False}
    assert {e for s in summaries for e in s["extras"]} == {"overhang", "bumper", "mast", "bracket"}
    greys = [
        m["rgb"] for s in summaries for m in s["materials"].values() if len(set(m["rgb"])) == 1
    ]
    assert min(g[0] for g in greys) < 0.15 and max(g[0] for g in greys) > 0.85  # black to white
    floor = [0.78, 0.62, 0.46]
    assert any(s["materials"]["body"]["rgb"] == floor for s in summaries)
    assert any(s["materials"]["body"]["texture"] for s in summaries)
    assert (
        min(s["height_m"] for s in summaries) < 0.2 and max(s["height_m"] for s in summaries) > 1.0
    )


def test_the_same_seed_writes_the_same_bytes(tmp_path: Path) -> None:
    a = generate_robot(5, tmp_path / "a" / "robot.urdf")
    b = generate_robot(5, tmp_path / "b" / "robot.urdf")
    assert a["materials"] == b["materials"]
    files_a = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files_a == sorted(p.name for p in (tmp_path / "b").iterdir())
    for name in files_a:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    generate_robot(6, tmp_path / "c" / "robot.urdf")
    assert (tmp_path / "c" / "robot.urdf").read_bytes() != (
        tmp_path / "a" / "robot.urdf"
    ).read_bytes()


@pytest.mark.parametrize("seed", [0, 5, 8])
def test_the_simulator_measures_the_designed_robot(tmp_path: Path, seed: int) -> None:
    summary = generate_robot(seed, tmp_path / "robot.urdf")
    model = robot_model(str(tmp_path / "robot.urdf"))
    pts = model.footprint.points
    # The top-view outline is 1-2 mm per pixel and slots under 2 cm are closed.
    assert np.ptp(pts[:, 0]) == pytest.approx(summary["length_m"], abs=0.01)
    assert np.ptp(pts[:, 1]) == pytest.approx(summary["width_m"], abs=0.01)
    assert model.height_m == pytest.approx(summary["height_m"], abs=0.01)
    assert len(model.wheels) == summary["wheels_and_casters"] - (
        int(summary["layout"][-1]) if "+" in summary["layout"] else 0
    )


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.urdf"
    assert main(["sim", "robot", "--seed", "3", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["urdf"] == str(out) and out.is_file()
    assert main(["sim", "robot", "--seed", "3", "--out", str(tmp_path / "r.txt")]) == 2
    assert "--out" in capsys.readouterr().err
