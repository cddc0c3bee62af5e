"""Table I: how many spins and frames per spin the field needs (exact masks and poses)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from trainer.experiments.common import (
    load_simulated,
    run_cell,
    settings_with,
    split_heldout,
    write_report,
)

log = logging.getLogger(__name__)


def run_sparsity(
    capture: Path,
    out: Path,
    spins: list[int],
    frames_per_spin: list[int],
    base: dict[str, Any],
) -> list[dict[str, Any]]:
    """Train one field per (spins, frames per spin) on the capture's first spins."""
    sim = load_simulated(capture)
    held_idx, rest = split_heldout(sim)
    held = sim.views.subset(np.array(held_idx))
    rows = []
    for s in spins:
        for f in frames_per_spin:
            row: dict[str, Any] = {"spins": s, "frames_per_spin": f}
            picked: list[int] = []
            for spin in range(s):
                mine = [i for i in rest if sim.spin_of[sim.views.frames[i]] == spin]
                if len(mine) < f:
                    break
                picked += [mine[int(k * len(mine) / f)] for k in range(f)]
            else:
                train = sim.views.subset(np.array(picked))
                row.update(run_cell(sim, train, held, settings_with(base, refine="off")))
                rows.append(row)
                write_report(out, ["spins", "frames_per_spin"], rows, TITLE, notes(base))
                continue
            log.warning("capture has too few spins/frames for %d x %d: skipped", s, f)
    write_report(out, ["spins", "frames_per_spin"], rows, TITLE, notes(base))
    return rows


TITLE = "Table I: spins x frames per spin"


def notes(base: dict[str, Any]) -> str:
    """How the table was made."""
    return (
        "True masks and poses (refine off), held-out: 8 frames of the first spin never trained "
        f"on; settings overrides: {base or 'quick profile defaults'}. LPIPS: n/a (no weights)."
    )
