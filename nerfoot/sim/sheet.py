"""A contact sheet (one PNG) of a capture and an evaluation set, with their truth drawn in.

Capture tiles show the detector box (green), the truth silhouette (red) and the truth
footprint under the robot (blue); evaluation tiles show the footprint mask (red).
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.atomic import write_bytes
from nerfoot.formats.capture import load_capture, load_truth
from nerfoot.formats.evalset import load_evalset
from nerfoot.geometry import Pose2D
from nerfoot.geometry.polygon import footprint_mask

log = logging.getLogger(__name__)

TILE = (320, 240)
COLUMNS = 4
Image = npt.NDArray[np.uint8]


def _outline(img: Image, mask: Image, color: tuple[int, int, int]) -> None:
    contours, _ = cv2.findContours(
        (mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    cv2.drawContours(img, contours, -1, color, 1, cv2.LINE_AA)


def label_tile(img: Image, text: str) -> Image:
    """`img` shrunk to a sheet tile (`TILE`) with `text` written at its top left."""
    tile = np.asarray(cv2.resize(img, TILE, interpolation=cv2.INTER_AREA), dtype=np.uint8)
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def capture_tiles(folder: Path, count: int) -> list[Image]:
    """`count` evenly spaced frames of a simulated capture with box, silhouette, footprint."""
    cap = load_capture(folder)
    truth = load_truth(folder)
    wanted = set(np.linspace(0, cap.frame_count - 1, count).round().astype(int).tolist())
    tiles = []
    for i, img in cap.read_frames():
        if i not in wanted:
            continue
        out = img.copy()
        _outline(out, truth.mask(i), (0, 0, 255))
        if i in truth.poses:
            fp = footprint_mask(truth.footprint, Pose2D(0.0, 0.0, 0.0), cap.camera, truth.poses[i])
            _outline(out, fp, (255, 128, 0))
        box = cap.boxes.get(i)
        if box is not None:
            p1 = (round(box.x1), round(box.y1))
            p2 = (round(box.x2), round(box.y2))
            cv2.rectangle(out, p1, p2, (0, 255, 0), 1)
        tiles.append(label_tile(out, f"capture frame {i}" + ("" if box else " (no box)")))
    return tiles


def evalset_tiles(folder: Path, count: int) -> list[Image]:
    """The first `count` images of an evaluation set with their footprint masks outlined."""
    ev = load_evalset(folder)
    tiles = []
    for k in range(min(count, len(ev))):
        out = ev.image(k)
        _outline(out, ev.mask(k), (0, 0, 255))
        tiles.append(label_tile(out, f"evalset {ev.items[k].image}"))
    return tiles


def grid(tiles: list[Image]) -> Image:
    """Tiles in rows of `COLUMNS`, the last row padded with black tiles."""
    tiles = list(tiles)
    while len(tiles) % COLUMNS:
        tiles.append(np.zeros((TILE[1], TILE[0], 3), np.uint8))
    rows = [np.hstack(tiles[r : r + COLUMNS]) for r in range(0, len(tiles), COLUMNS)]
    return np.vstack(rows)


def write_png(out: Path, img: Image) -> None:
    """Write `img` as a PNG at `out`, atomically."""
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    write_bytes(out, png.tobytes())


def contact_sheet(capture: Path, evalset: Path, out: Path, per_part: int = 8) -> Path:
    """Write a PNG grid of capture frames and evaluation images; returns its path."""
    tiles = capture_tiles(capture, per_part) + evalset_tiles(evalset, per_part)
    write_png(out, grid(tiles))
    log.info("contact sheet %s: %d tiles", out, len(tiles))
    return out
