"""What both experiments share: loading a simulated capture, one trained cell, the report."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import pyplot as plt

from nerfoot import atomic
from nerfoot.errors import InputError
from nerfoot.formats.capture import Capture, CaptureTruth, load_capture, load_truth
from trainer.footprint.extract import FootprintSettings, extract_footprint
from trainer.nerf.config import NerfSettings
from trainer.nerf.inputs import frames_to_views
from trainer.nerf.plane import rotation_errors_deg
from trainer.nerf.train import train_field
from trainer.nerf.training_views import Views

log = logging.getLogger(__name__)
matplotlib.use("Agg")

HELDOUT = 8
"""Held-out frames, spread over the first spin, shared by every cell of a table."""


@dataclass
class Simulated:
    """A simulated capture with its truth, every frame loaded with its true mask and pose."""

    capture: Capture
    truth: CaptureTruth
    views: Views
    spin_of: dict[int, int]
    """Frame -> which spin (0, 1, ...) it belongs to, from the true heading."""


def load_simulated(folder: Path) -> Simulated:
    """Load a simulated capture (it must have `truth/`): frames, true masks and poses."""
    capture = load_capture(folder)
    if not (folder / "truth").is_dir():
        raise InputError("experiments need a simulated capture (with truth/)", path=folder)
    truth = load_truth(folder)
    frames = sorted(f for f in truth.poses if f < capture.frame_count)
    views = frames_to_views(capture, frames, truth.poses, truth.mask_path)
    yaw = np.unwrap(np.array([truth.yaw[f] for f in frames]))
    turns = np.abs(yaw - yaw[0]) / (2 * np.pi)
    spin_of = {f: int(t + 1e-6) for f, t in zip(frames, turns, strict=True)}
    return Simulated(capture, truth, views, spin_of)


def split_heldout(sim: Simulated) -> tuple[list[int], list[int]]:
    """(held-out positions, the rest): `HELDOUT` evenly spread frames of the first spin."""
    first = [i for i, f in enumerate(sim.views.frames) if sim.spin_of[f] == 0]
    if len(first) < 2 * HELDOUT:
        raise InputError(
            f"the first spin needs at least {2 * HELDOUT} frames", path=sim.capture.root
        )
    step = len(first) / HELDOUT
    held = [first[int(step * (k + 0.5))] for k in range(HELDOUT)]
    rest = [i for i in range(len(sim.views.frames)) if i not in set(held)]
    return held, rest


def run_cell(sim: Simulated, train: Views, held: Views, settings: NerfSettings) -> dict[str, Any]:
    """Train one field; its held-out image metrics, pose error and footprint error."""
    t0 = time.perf_counter()
    result = train_field(train, settings, heldout=held)
    fp = extract_footprint(result.field, FootprintSettings())
    truth_fp = sim.truth.footprint
    refined = np.stack([result.poses[f] for f in train.frames])
    true = np.stack([sim.truth.poses[f] for f in train.frames])
    row = {
        "psnr_box": result.metrics.get("psnr_box"),
        "psnr_box_ex_edge": result.metrics.get("psnr_box_ex_edge"),
        "ssim_box": result.metrics.get("ssim_box"),
        "psnr_frame": result.metrics.get("psnr_frame"),
        "ssim_frame": result.metrics.get("ssim_frame"),
        "angle_rms_start_deg": _rms(rotation_errors_deg(train.poses, true)),
        "angle_rms_deg": _rms(rotation_errors_deg(refined, true)),
        "footprint_iou": fp.footprint.iou(truth_fp),
        "footprint_hausdorff_m": fp.footprint.hausdorff(truth_fp),
        "footprint_area_error_pct": 100 * (fp.footprint.area - truth_fp.area) / truth_fp.area,
        "iterations": result.metrics["iterations"],
        "train_seconds": result.metrics["train_seconds"],
        "seconds": round(time.perf_counter() - t0, 1),
    }
    log.info("cell: %s", row)
    return row


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


COLUMNS = [
    ("psnr_box", "PSNR box", "{:.2f}"),
    ("ssim_box", "SSIM box", "{:.3f}"),
    ("psnr_box_ex_edge", "PSNR box, mask edge out", "{:.2f}"),
    ("psnr_frame", "PSNR frame", "{:.2f}"),
    ("angle_rms_deg", "angle RMS (deg)", "{:.2f}"),
    ("footprint_iou", "footprint IoU", "{:.3f}"),
    ("footprint_hausdorff_m", "Hausdorff (cm)", "{:.1f}"),
    ("footprint_area_error_pct", "area err (%)", "{:+.1f}"),
    ("iterations", "steps", "{}"),
    ("train_seconds", "train s", "{:.0f}"),
]


def markdown_table(keys: list[str], rows: list[dict[str, Any]], title: str, notes: str) -> str:
    """A Markdown table: the cell's key columns, then the metrics (LPIPS: no weights here)."""
    head = [*keys, *(c[1] for c in COLUMNS)]
    lines = [f"# {title}", "", notes, "", "| " + " | ".join(head) + " |"]
    lines.append("|" + "---|" * len(head))
    for row in rows:
        cells = [str(row[k]) for k in keys]
        for key, _, fmt in COLUMNS:
            v = row.get(key)
            if v is None:
                cells.append("n/a")
            elif key == "footprint_hausdorff_m":
                cells.append(fmt.format(100 * v))
            else:
                cells.append(fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(
    out: Path, keys: list[str], rows: list[dict[str, Any]], title: str, notes: str
) -> None:
    """table.md, results.json and plot.png (PSNR and footprint IoU per cell)."""
    atomic.write_text(out / "table.md", markdown_table(keys, rows, title, notes))
    atomic.write_json(out / "results.json", {"title": title, "notes": notes, "rows": rows})
    labels = ["/".join(str(r[k]) for k in keys) for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    x = np.arange(len(rows))
    a.bar(x, [r.get("psnr_box") or 0 for r in rows], color="tab:blue")
    a.set_ylabel("held-out PSNR in box (dB)")
    b.bar(x, [r.get("footprint_iou") or 0 for r in rows], color="tab:green")
    b.set_ylabel("footprint IoU")
    b.set_ylim(0.8, 1.0)
    for ax in (a, b):
        ax.set_xticks(x, labels, rotation=45, ha="right", fontsize=8)
        ax.set_xlabel(" / ".join(keys))
    fig.suptitle(title)
    fig.tight_layout()
    with atomic.atomic_path(out / "plot.png", suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def settings_with(base: dict[str, Any], **over: Any) -> NerfSettings:
    """NerfSettings from the experiment's base overrides plus this cell's."""
    return NerfSettings.model_validate({**base, **over})
