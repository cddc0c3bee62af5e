"""`nerfoot check-capture`'s contact sheet: frames spread over the capture with their boxes
(green; "no box" where there is none), and under them every verdict, green where it passes
and red where it fails."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from nerfoot.formats.capture import Capture
from nerfoot.sim.sheet import COLUMNS, TILE, Image, grid, label_tile, write_png
from trainer.capture.readiness import Readiness

LINE_PX = 22


def _frame_tile(cap: Capture, frame: int, img: Image) -> Image:
    out = img.copy()
    box = cap.boxes.get(frame)
    if box is not None:
        p1, p2 = (round(box.x1), round(box.y1)), (round(box.x2), round(box.y2))
        cv2.rectangle(out, p1, p2, (0, 255, 0), max(1, cap.camera.width // 320))
    return label_tile(out, f"frame {frame}" + ("" if box is not None else " (no box)"))


def _verdict_panel(readiness: Readiness) -> Image:
    lines = [("training would work" if readiness.ok else "training would fail", readiness.ok)]
    for name, v in readiness.verdicts.items():
        limit = "" if v.threshold is None else f" (threshold {v.threshold:g})"
        lines.append((f"{'ok  ' if v.ok else 'FAIL'} {name}: {v.value}{limit}", v.ok))
    panel = np.zeros((LINE_PX * (len(lines) + 1), TILE[0] * COLUMNS, 3), np.uint8)
    for k, (text, ok) in enumerate(lines):
        colour = (80, 220, 80) if ok else (60, 60, 255)
        origin = (8, LINE_PX * (k + 1))
        cv2.putText(panel, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.55, colour, 1, cv2.LINE_AA)
    return panel


def write_sheet(cap: Capture, readiness: Readiness, out: Path) -> Path:
    """Write the sheet PNG to `out`; returns it."""
    frames = readiness.measures.sheet
    tiles = [_frame_tile(cap, f, frames[f]) for f in sorted(frames)]
    write_png(out, np.vstack([grid(tiles), _verdict_panel(readiness)]))
    return out
