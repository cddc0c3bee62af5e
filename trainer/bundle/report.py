"""The training report in bundle/report/: one HTML page with metrics and plots."""

from __future__ import annotations

import html
import json
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import matplotlib
import numpy as np
import numpy.typing as npt

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from nerfoot import atomic

Overlay = tuple[npt.NDArray[np.uint8], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]
"""(RGB image, truth mask, predicted mask)"""


def overlay(
    image: npt.NDArray[np.uint8], truth: npt.NDArray[np.bool_], pred: npt.NDArray[np.bool_]
) -> npt.NDArray[np.uint8]:
    """The image with the predicted footprint tinted red and the truth outlined in green."""
    out = image.copy()
    red = np.array([255, 40, 40], np.float32)
    out[pred] = (0.55 * out[pred] + 0.45 * red).astype(np.uint8)
    contours, _ = cv2.findContours(truth.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, (40, 255, 40), 1)
    return out


def sample_grid(samples: Sequence[Overlay], path: Path, columns: int = 4) -> None:
    """Prediction overlays tiled into one PNG."""
    tiles = [overlay(*s) for s in samples]
    if not tiles:
        return
    h, w = tiles[0].shape[:2]
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    rows = [
        np.hstack([cv2.resize(t, (w, h)) for t in tiles[i : i + columns]])
        for i in range(0, len(tiles), columns)
    ]
    cv2.imwrite(str(path), np.vstack(rows)[..., ::-1])


def ccr_histogram(ccrs: Mapping[str, Sequence[float]], path: Path) -> None:
    """Histogram of per-image CCR for each model."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for name, values in ccrs.items():
        ax.hist(
            values,
            bins=[i / 40 for i in range(41)],
            alpha=0.6,
            label=f"{name} (mean {np.mean(values):.3f})",
        )
    ax.set_xlabel("CCR")
    ax.set_ylabel("images")
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def psnr_plot(field_metrics: Mapping[str, Any], path: Path) -> bool:
    """PSNR per training step of the field, when its metrics hold such a history."""
    series = {
        k: v
        for k, v in field_metrics.items()
        if "psnr" in k.lower()
        and isinstance(v, list)
        and v
        and all(isinstance(x, int | float) for x in v)
    }
    if not series:
        return False
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for k, v in series.items():
        ax.plot(v, label=k)
    ax.set_xlabel("step")
    ax.set_ylabel("PSNR (dB)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _table(obj: Mapping[str, Any]) -> str:
    rows = [
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_fmt(v))}</td></tr>"
        for k, v in obj.items()
        if not isinstance(v, list)
    ]
    return "<table>" + "".join(rows) + "</table>"


def _fmt(v: Any) -> str:
    """A metric as text: floats to 4 digits, nested objects inline, lists left out."""
    if isinstance(v, Mapping):
        inner = ", ".join(f"{a}: {_fmt(b)}" for a, b in v.items() if not isinstance(b, list))
        return "{" + inner + "}"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_report(
    folder: Path,
    *,
    metrics: Mapping[str, Any],
    field_metrics: Mapping[str, Any] | None,
    curves: Path | None,
    downward: npt.NDArray[np.uint8] | None,
    samples: Sequence[Overlay],
    ccrs: Mapping[str, Sequence[float]],
) -> None:
    """Write index.html and its figures into `folder` (which must exist)."""
    figures: list[tuple[str, str]] = []
    if curves is not None and curves.is_file():
        shutil.copyfile(curves, folder / "losses.png")
        figures.append(("Segmenter training: losses and validation", "losses.png"))
    if field_metrics and psnr_plot(field_metrics, folder / "psnr.png"):
        figures.append(("Radiance field: PSNR", "psnr.png"))
    if downward is not None:
        cv2.imwrite(str(folder / "footprint.png"), downward[..., ::-1])
        figures.append(("Footprint (green) over the field's downward view", "footprint.png"))
    if samples:
        sample_grid(samples, folder / "samples.png")
        figures.append(
            ("Predictions (red) and true footprint (green) on held-out images", "samples.png")
        )
    if ccrs:
        ccr_histogram(ccrs, folder / "ccr_hist.png")
        figures.append(("CCR on held-out images", "ccr_hist.png"))
    (folder / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    body = ["<h1>NeRFoot training report</h1>", "<h2>Metrics</h2>", _table(metrics)]
    if field_metrics:
        body += ["<h2>Radiance field</h2>", _table(field_metrics)]
    for title, name in figures:
        body.append(f"<h2>{html.escape(title)}</h2><img src='{name}' alt='{html.escape(title)}'>")
    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>NeRFoot report</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
        "th{text-align:left;padding-right:1em}img{max-width:100%}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )
    (folder / "index.html").write_text(page, encoding="utf-8")


def add_section(folder: Path, key: str, title: str, body: str, files: Mapping[str, Path]) -> None:
    """Put a section into an existing report: `body` (HTML) under `title`, with `files`
    (name in the report -> source) copied beside index.html. A section of the same `key`
    is replaced, so a re-run updates it; index.html is rewritten atomically."""
    index = folder / "index.html"
    page = index.read_text(encoding="utf-8")
    begin, end = f"<!-- section:{key} -->", f"<!-- /section:{key} -->"
    if begin in page and end in page:
        page = page[: page.index(begin)] + page[page.index(end) + len(end) :]
    for name, source in files.items():
        shutil.copyfile(source, folder / name)
    section = f"{begin}<h2>{html.escape(title)}</h2>{body}{end}"
    page = page.replace("</body>", section + "</body>", 1)
    atomic.write_text(index, page)
