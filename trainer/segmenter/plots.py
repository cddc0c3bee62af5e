"""Training curves of the segmenter as a PNG (matplotlib, no display)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def plot_history(history: list[dict[str, Any]], path: Path) -> None:
    """Losses and validation CCR / heading error per epoch."""
    epochs = [h["epoch"] for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    for key in ("bce", "dice", "heading"):
        a.plot(epochs, [h.get(key, float("nan")) for h in history], label=key)
    a.set_xlabel("epoch")
    a.set_ylabel("training loss")
    a.set_yscale("log")
    a.legend()
    b.plot(epochs, [h.get("val_ccr_mean", float("nan")) for h in history], "g-", label="val CCR")
    b.set_xlabel("epoch")
    b.set_ylabel("validation CCR")
    c = b.twinx()
    c.plot(epochs, [h.get("val_heading_err_deg_median", float("nan")) for h in history], "r--")
    c.set_ylabel("median heading error (deg)", color="r")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
