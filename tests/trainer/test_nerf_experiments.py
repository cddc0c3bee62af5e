"""The experiments' report (table, results, plot) and their command-line checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nerfoot.cli import main
from tests.trainer.nerf_scene import make_scene
from trainer.experiments.common import write_report
from trainer.experiments.pose_noise import spin_noise
from trainer.nerf.plane import rotation_errors_deg


def test_spin_noise_has_the_asked_rms() -> None:
    poses = make_scene(frames=400, width=16, height=12).truth_poses
    noisy = spin_noise(poses, 5.0, np.random.default_rng(0))
    rms = float(np.sqrt(np.mean(rotation_errors_deg(noisy, poses, align=False) ** 2)))
    assert 4.5 < rms < 5.5


def test_report_writes_table_results_and_plot(tmp_path: Path) -> None:
    rows = [
        {
            "error_deg": 5.0,
            "optimiser": "plane",
            "psnr_box": 30.1,
            "ssim_box": 0.95,
            "footprint_iou": 0.96,
            "footprint_hausdorff_m": 0.015,
            "iterations": 10,
        },
        {"error_deg": 5.0, "optimiser": "se3", "psnr_box": None, "footprint_iou": 0.9},
    ]
    write_report(tmp_path, ["error_deg", "optimiser"], rows, "Table II", "notes")
    table = (tmp_path / "table.md").read_text()
    assert "| 5.0 | plane | 30.10 | 0.950 |" in table and "1.5" in table and "n/a" in table
    assert json.loads((tmp_path / "results.json").read_text())["rows"][1]["optimiser"] == "se3"
    assert (tmp_path / "plot.png").stat().st_size > 1000


def test_experiment_cli_rejects_bad_input(tmp_path: Path) -> None:
    out = ["--out", str(tmp_path / "o")]
    assert main(["experiment", "pose-noise", str(tmp_path), *out, "--set", "{bad"]) == 2
    assert main(["experiment", "pose-noise", str(tmp_path), *out, "--optimisers", "adam"]) == 2
    assert main(["experiment", "sparsity", str(tmp_path), *out, "--spins", "a"]) == 2
