"""Table II: initial pose error, the default (se3) and the plane optimiser."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.geometry.transforms import make_transform, rot_z
from trainer.experiments.common import (
    load_simulated,
    run_cell,
    settings_with,
    split_heldout,
    write_report,
)
from trainer.nerf.plane import Poses
from trainer.nerf.training_views import Views

log = logging.getLogger(__name__)

TITLE = "Table II: initial pose error, default (se3) vs plane optimiser"


def spin_noise(poses: Poses, sigma_deg: float, rng: np.random.Generator) -> Poses:
    """Poses with Gaussian error on each frame's spin angle (RMS `sigma_deg`)."""
    out = poses.copy()
    for i, d in enumerate(rng.normal(0.0, np.radians(sigma_deg), len(poses))):
        out[i] = poses[i] @ make_transform(rot_z(float(d)), np.zeros(3))
    return out


def _noisy(views: Views, sigma: float, rng: np.random.Generator) -> Views:
    return Views(
        views.camera, views.frames, views.images, views.masks, spin_noise(views.poses, sigma, rng)
    )


def run_pose_noise(
    capture: Path,
    out: Path,
    errors: list[float],
    optimisers: list[str],
    base: dict[str, Any],
    *,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Train one field per (error, optimiser); error 0 is the baseline (refine off)."""
    sim = load_simulated(capture)
    held_idx, rest = split_heldout(sim)
    rows = []
    for err in errors:
        rng = np.random.default_rng(seed)
        train = _noisy(sim.views.subset(np.array(rest)), err, rng)
        held = _noisy(sim.views.subset(np.array(held_idx)), err, rng)
        for opt in ["off"] if err == 0 else optimisers:
            row: dict[str, Any] = {"error_deg": err, "optimiser": opt}
            row.update(run_cell(sim, train, held, settings_with(base, refine=opt)))
            rows.append(row)
            write_report(out, ["error_deg", "optimiser"], rows, TITLE, notes(base))
    return rows


def notes(base: dict[str, Any]) -> str:
    """How the table was made."""
    return (
        "True masks; poses = truth with Gaussian error of the given RMS on every frame's spin "
        "angle (held-out frames too, aligned to the frozen field before the metrics); angle "
        "RMS = training poses vs truth after removing one global rotation. Settings overrides: "
        f"{base or 'quick profile defaults'}. LPIPS: n/a (no weights on disk)."
    )
